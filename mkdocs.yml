site_name: ddtune
site_description: Data-driven controller tuning (VRFT, M-VRFT-D, FRIT, FRIT-RLS, V-Tiger) as a declarative Hydra + MLflow pipeline
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Configuration: configuration.md
  - Plants: plants.md
  - FMU plants: fmu.md
  - Live devices: devices.md
  - Methods:
      - VRFT: methods/vrft.md
      - M-VRFT-D and Table 1: methods/mvrft.md
      - FRIT and FRIT-RLS: methods/frit.md
      - V-Tiger: methods/vtiger.md
      - Multivariable VRFT: methods/mimo.md
  - Verdicts: verdicts.md
  - Predictions: prediction.md
  - Sweeps and clusters: sweeps.md
  - Outputs, MLflow and reports: outputs.md
  - Bad input and failures: errors.md
  - Benchmarks: benchmarks.md
  - Architecture: architecture.md
  - API:
      - methods: api/methods.md
      - plants: api/plants.md
      - pipeline: api/pipeline.md
  - References: references.md

markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            show_if_no_docstring: false
            show_signature_annotations: false
            merge_init_into_class: true
