site_name: reefscout
site_description: Underwater robots that learn what a scientist finds interesting, over a slow acoustic link
docs_dir: docs
site_dir: site
repo_url: ""
theme:
  name: material
  features: [navigation.sections, content.code.copy]
hooks:
  - docs/_hooks.py
exclude_docs: |
  _hooks.py
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            members_order: source
            show_root_heading: true
            merge_init_into_class: true
            show_if_no_docstring: false
            filters: ["!^_"]
validation:
  links:
    not_found: warn
    anchors: info
nav:
  - Home: index.md
  - User guide:
      - guide/index.md
      - guide/conventions.md
      - guide/io.md
      - guide/world.md
      - guide/color.md
      - guide/semantics.md
      - guide/fusion.md
      - guide/olp.md
      - guide/explore.md
      - guide/fleet.md
      - guide/supervisor.md
      - guide/demo.md
      - guide/parallel.md
      - guide/real-data.md
      - guide/field.md
  - Extending: extending.md
  - Architecture: architecture.md
  - Do labels pay?: labels.md
  - Design notes: design-notes.md
  - Benchmarks: benchmarks.md
  - Supervisor security: supervisor-security.md
  - API reference:
      - reference/protocols.md
      - reference/core.md
      - reference/io.md
      - reference/field.md
      - reference/world.md
      - reference/color.md
      - reference/semantics.md
      - reference/fusion.md
      - reference/olp.md
      - reference/explore.md
      - reference/fleet.md
      - reference/supervisor.md
