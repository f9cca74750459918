# The user guides (docs/*.md) and the API reference generated from the docstrings
# (docs/api/*.md, mkdocstrings). Build: mkdocs build --strict (warnings are errors);
# tests/test_docs.py runs it.
site_name: percussion
site_description: Velocity and damage after a collision (Freddi–Frémond theory, Q1–P0 finite elements)
docs_dir: docs
site_dir: site
strict: true
theme:
  name: mkdocs
nav:
  - Home: index.md
  - The paper's claims: paper-claims.md
  - Reproduction:
      - percussion reproduce: reproduction.md
      - The report: reproduction/report.md
  - Scenarios: scenarios.md
  - Outputs: outputs.md
  - Solver: solver.md
  - Sweeps: sweep.md
  - Calibration: calibration.md
  - Mesh objectivity: mesh_objectivity.md
  - Temperature: thermal.md
  - Performance: performance.md
  - Troubleshooting: troubleshooting.md
  - Developing: developing.md
  - API reference:
      - Overview: api/index.md
      - percussion.api: api/api.md
      - percussion.scenario: api/scenario.md
      - percussion.mesh: api/mesh.md
      - percussion.operators, discrete: api/discrete.md
      - percussion.functional: api/functional.md
      - percussion.solver: api/solver.md
      - percussion.post: api/post.md
      - percussion.output: api/output.md
      - percussion.studies: api/studies.md
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
markdown_extensions:
  - tables
  - toc:
      permalink: true
# every page in the nav, every link and anchor resolved: anything else is a warning,
# and --strict makes it an error
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
