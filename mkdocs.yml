# The documentation site: python -m mkdocs build --strict (tests/test_docs.py builds it), mkdocs serve to browse.
# Pages under docs/generated/ are written by scripts/docs_pages.py, which is also the hook below.
site_name: taichi_gear
site_description: Stochastic spur-gear dynamics with backlash by path integration and Monte Carlo, in Taichi kernels
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: light mode}

nav:
  - Home: index.md
  - Getting started: getting_started.md
  - Notebook tour: notebook.md
  - Commands and options: generated/commands.md
  - How far a result can be trusted: trust.md
  - Numerics: numerics.md
  - Physical units: physical_units.md
  - Performance: performance.md
  - Validation gallery: generated/gallery.md
  - API reference:
      - Public API: generated/api.md
      - density.checked: api/checked.md
      - trust: api/trust.md
      - params: api/params.md
      - physical: api/physical.md
      - analysis.summary: api/summary.md
      - analysis.rice: api/rice.md
      - peaks: api/peaks.md
      - density.mixing: api/mixing.md
      - io: api/io.md
  - Developers: developers.md
  - 0.1.0 manual (archived): manual.md

# fragments that pages include (pymdownx.snippets), not pages of their own
exclude_docs: |
  generated/parts/

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

hooks:
  - scripts/docs_pages.py

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - attr_list
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [docs/generated/parts, .]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            merge_init_into_class: true
            filters: ["!^_"]
