# The documentation site: `mkdocs build --strict` (run by .ci/run; warnings are errors).
# Reference pages are generated: the CLI from the click commands (mkdocs-click), the API from the
# docstrings (mkdocstrings), the configuration keys from the schema (docs/hooks/reference.py).
site_name: haptic-pin
site_description: Design and verify force-control laws of closed-chain haptic mechanisms on Pinocchio
docs_dir: docs
strict: true
theme:
  name: readthedocs
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - attr_list
  - mkdocs-click
  - pymdownx.superfences
hooks:
  - docs/hooks/reference.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
exclude_docs: |
  hooks/
  make_figures.py
  make_screenshots.py
  regenerate.py
  quoted.py
nav:
  - Home: index.md
  - Guides:
      - The commands, one by one: guide/commands.md
      - Python: guide/python.md
      - Describing a mechanism: guide/mechanism.md
      - Bring your own mechanism: guide/own-mechanism.md
      - Joints beyond one dof: guide/joints.md
      - A desktop delta: guide/delta.md
      - What the user feels (buzz): guide/rendering.md
      - The hand at the grip: guide/hand.md
      - The passivity layer: guide/passivity.md
      - The 3-D view: guide/view.md
      - "Identification (uncertainty, out-of-class validation)": guide/identification.md
      - Hardening: guide/hardening.md
      - Running the law in real time: guide/realtime.md
      - Notebooks: guide/notebooks.md
      - How it is checked: guide/checks.md
      - Benchmarks: guide/benchmarks.md
  - Reference:
      - Command line: reference/cli.md
      - Configuration keys: reference/config.md
      - Input files: reference/files.md
      - Python API: reference/api.md
