# The documentation site: `make docs` builds it into site/ with warnings as errors
# (tests/test_docs.py runs the same strict build). The API reference pages are generated
# from the docstrings (numpydoc style) by docs/hooks/api_pages.py, one page per module.
site_name: flexlv
site_description: Ascent flight dynamics and attitude control of flexible launch vehicles
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - docs/hooks/api_pages.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            heading_level: 1
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
exclude_docs: |
  hooks/
