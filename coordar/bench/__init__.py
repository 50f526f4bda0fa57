"""The benchmark behind ``coordar bench``: cases in, figures out (knows nothing of sim_scenes).

Modules:
    cases   :class:`BenchCase`, one query with its ground truth and K posed references (.npz).
    runner  :class:`MethodRunner` (single- and K-reference runs of any estimator, every
            selector on the same hypotheses), :class:`CaseEvaluator` (ADD, ADD-S, MSSD, MSPD,
            VSD), per-case records.
    report  records -> rows (``results.json``), ``results.md`` tables and PNG plots.
    oracles  what only the benchmark may know: the ground-truth ROC stand-ins for the network
            (the ``gt-roc`` and ``tokenizer-oracle`` ceilings) and the ``oracle`` choice among
            an estimate's hypotheses.
    tracking  the first-frame tracking protocol (``coordar track``): every later frame of a
            sequence estimated from the first alone and scored against its ground truth.
    bop_cases  cases from a BOP-format dataset (the reference protocol) and the estimates as
            BOP19 results.

Example::

    from coordar.bench import MethodRunner, run_cases, write_report
    from coordar.baselines.o3d_registration import O3DRegistration
    from coordar.bench.runner import O3D_SELECTORS

    runner = MethodRunner("o3d", O3DRegistration(), selectors=O3D_SELECTORS,
                          cheap_selector="fitness")
    records = run_cases(cases, [runner])
    rows = write_report("out/", {"pairs": len(cases)}, records)
"""

from coordar.bench.cases import BenchCase
from coordar.bench.report import ROTATION_BINS, aggregate, rotation_bin, write_report
from coordar.bench.runner import CaseEvaluator, MethodRunner, Variant, run_cases

__all__ = ["BenchCase", "CaseEvaluator", "MethodRunner", "ROTATION_BINS", "Variant",
           "aggregate", "rotation_bin", "run_cases", "write_report"]
