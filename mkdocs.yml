site_name: dcdac-jax
site_description: DCDAC (deep RL with fused adaptive-weighted demonstration data) in JAX, with a batched RoboCup half-field-offense simulator
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy

# docs/hooks.py: the lab notebook (experiments/results/) in the site, links between the trees
# checked; the API pages list the package's modules as they are on disk
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py
  __pycache__/

validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false
              warn_unknown_params: false
            show_submodules: true
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true

nav:
  - Home: index.md
  - Install and test: install.md
  - Guide:
      - Train, resume, read a run: train.md
      - What a run survives: faults.md
      - Evaluate and compare: evaluate.md
      - Sweeps and ablations: sweeps.md
      - The simulator and its API: simulator.md
      - Play in the real server: hfo.md
      - Replays and plots: replays.md
      - Reproducibility: reproducibility.md
  - Develop:
      - Architecture: architecture.md
      - Extending: extending.md
      - Contributing: CONTRIBUTING.md
      - Changelog: CHANGELOG.md
  - Results:
      - Table 2: results.md
      - The lab notebook: experiments/results/README.md
      - Figures 5-7 and Table 2: experiments/results/figures/README.md
      - Ablations: experiments/results/ablations/README.md
      - Departures from the paper: experiments/results/departures/README.md
      - The default job: experiments/results/default-job/README.md
      - Calibration: experiments/results/calibration/README.md
      - Benchmarks: experiments/results/benchmarks/README.md
      - The real HFO server: experiments/results/hfo/README.md
      - Examples: experiments/results/examples/README.md
      - Replays: experiments/results/replays/README.md
      - Reference runs: experiments/results/reference-runs/README.md
      - Reproducibility across machines: experiments/results/reproducibility/README.md
  - API reference:
      - api/index.md
      - dcdac_jax.soccer: api/soccer.md
      - dcdac_jax.demo: api/demo.md
      - dcdac_jax.learn: api/learn.md
      - dcdac_jax.adapters: api/adapters.md
      - The other modules: api/modules.md
