"""The 2023 paper's distributed baselines (DGS, ASAPP) as pure maths, on split pose graphs.

BASELINES.md sections 1, 2, 7 and 8 are the specification. :mod:`~uavrel.baselines.posegraph`
splits a g2o pose graph into robots and evaluates the SE-Sync objective;
:mod:`~uavrel.baselines.linear_gs` is the block Gauss--Seidel solver both DGS stages use;
:mod:`~uavrel.baselines.dgs` and :mod:`~uavrel.baselines.asapp` are the two methods;
:mod:`~uavrel.baselines.pgo` runs a named scheme on a split (``uavrel pgo``).
"""
