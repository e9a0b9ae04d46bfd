"""The study: sweep files, the chunked resumable runner, the results store, statistics,
figures, the benchmark and the command line.

    sweep_spec, sweep   sweep files and their validation; the runner
    store, stats        atomic writes, provenance, manifests; the one summary with intervals
    experiments         run_batch, metrics.json, the paper's figures
    figures, bench      the figures and sweep plots; throughput against the physics ceiling
    cli                 mjx-regrasp
"""
