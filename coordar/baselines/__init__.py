"""Classical peers the benchmark runs side by side with CoordAR."""
