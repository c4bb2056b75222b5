"""CoreSLAM / tinySLAM with random-mutation hill climbing (RMHC), compiled with numba.

Pure modules: `config` (parameters), `grid` (the 16-bit map and its kernels), `scan` (beam
selection and de-skewing), `rmhc` (the pose search), `slam` (the `CoreSlam` class), `logs`
(log readers), `mapio` (map and trajectory files). Adapters: `node` (LCM), `cli` (offline runs).
"""
