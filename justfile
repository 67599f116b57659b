# Recipes only chain CLI or cargo calls; every piece of logic lives in the crates.

# the default pipeline on the nominal satellite
run *ARGS:
    cargo run --release -p asfm -- run {{ARGS}}

# rerun one stage of a run folder
stage NAME RUN *ARGS:
    cargo run --release -p asfm -- stage {{NAME}} --run {{RUN}} {{ARGS}}

# the tests (the README's command)
test:
    cargo test --workspace

# what CI checks
check:
    cargo fmt --all -- --check
    cargo clippy --workspace --all-targets -- -D warnings
    cargo test --workspace

# criterion benches of every crate (a short pass: `just bench --bench '*' -- --quick`)
bench *ARGS:
    cargo bench --workspace {{ARGS}}

# asfm against numpy/LAPACK, scikit-learn, SciPy and Ceres on the same data, one table
# (documented in tools/README.md; PEERS_THREADS, PEERS_RUNS as in tools/peers/run.sh)
peers *ARGS:
    bash tools/peers/run.sh {{ARGS}}

# regenerate the committed fixtures
fixtures:
    cargo run --release -p asfm -- run --out fixtures/small --set sim.points=300 --set sim.frames=30 --until sim

# motion segmentation on Hopkins155-format sequences (one NAME_truth.mat per folder in DIR):
# the per-sequence table, means by kind and number of motions, time, published figures
# (ARGS: --k auto, --set segment.key=value); e.g. just hopkins ../shared/data/hopkins
hopkins DIR *ARGS:
    cargo run --release -p asfm -- hopkins {{DIR}} {{ARGS}}

# the seed's experiments (docs/SWEEPS.md): just sweep illumination sweeps/illum --jobs 2
# (ARGS: --jobs N, --set stage.key=value, --emit-jobs FILE; PRESET: illumination, nmc-completion)
sweep PRESET OUT *ARGS:
    cargo run --release -p asfm -- sweep --preset {{PRESET}} --out {{OUT}} {{ARGS}}

# the pipeline's wall time, per-stage time, peak memory and sightings, one child run at a time:
# the default NMC scene, the fly-by default, 8000 points x 200 frames and 20000 x 500, into
# docs/results/pipeline-bench/ (README.md table, bench.csv, bench.png log-log with each stage's
# fitted slope). ARGS: --runs N (median), --sizes default,flyby,8000x200, --out DIR
bench-pipeline *ARGS:
    cargo run --release -p asfm -- bench-pipeline {{ARGS}}

# a single-node Slurm on this host (installs slurm-wlm and munge if missing) runs a small sweep
# as a job array; the collected summary is compared with the same sweep run locally
# (tools/slurm/run.sh; docs/SWEEPS.md "Slurm, verified"; not in CI)
slurm-sweep OUT:
    cargo build --release -p asfm
    bash tools/slurm/run.sh {{OUT}}
