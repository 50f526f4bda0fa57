"""The BOP format: datasets in and out, results out (no simulator needed).

Modules:
    format       the folder layout and the JSON fields (rotations row-major, mm, boxes).
    ply          PLY meshes (ascii and binary) read and written.
    images       RGB, 16-bit depth (``depth_scale``) and mask PNGs.
    models_info  extents, diameter and discrete symmetries of a model.
    writer       :class:`BopWriter`: models and annotated images -> a dataset folder.
    dataset      :class:`BopDataset`: one split of a dataset folder, checked when opened.
    results      BOP19 results CSV (``scene_id,im_id,obj_id,score,R,t,time``).

The benchmark's protocol on BOP datasets is in :mod:`coordar.bench.bop_cases`; the simulated
exporter is ``coordar export-bop``.
"""

from coordar.bop.dataset import BopAnnotation, BopDataset, BopFrame, BopModel
from coordar.bop.results import BopEstimate, read_bop19_csv, results_filename, write_bop19_csv
from coordar.bop.writer import BopInstance, BopWriter

__all__ = ["BopAnnotation", "BopDataset", "BopEstimate", "BopFrame", "BopInstance", "BopModel",
           "BopWriter", "read_bop19_csv", "results_filename", "write_bop19_csv"]
