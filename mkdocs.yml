site_name: jflex
site_description: JAX engine for flexible multibody dynamics
repo_url: https://github.com/jflex/jflex
theme:
  name: readthedocs
  highlightjs: true
docs_dir: docs
nav:
  - Home: index.md
  - Command line: cli.md
  - Examples: examples.md
  - Result files: results.md
  - Architecture: architecture.md
  - API reference:
      - Simulation and solution: api/simulate.md
      - Models (jflex.mbs): api/mbs.md
      - Beams (jflex.fem): api/fem.md
      - Solvers: api/solvers.md
      - Examples registry: api/examples.md
      - Results, sweeps and export: api/output.md
      - Process settings: api/settings.md
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/griffe_markdown.py:MarkdownDocstrings
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            show_signature_annotations: false
            separate_signature: true
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - toc:
      permalink: true
