"""Environment throughput benchmark (see ``dcdac_jax.bench``); same as ``dcdac bench``.

python experiments/bench_env.py [--scenarios 2v2 4v5] [--lanes 1 64 1024 4096] [--out FILE]
"""

from dcdac_jax.bench import bench_env_main

if __name__ == "__main__":
    bench_env_main()
