# The manual: `make docs` generates docs/reference/parameters.md and builds it into site/.
site_name: GIST-ILC on a flexure-joint H-gantry
site_description: The manual of the ROS 2 Jazzy reproduction of GIST-ILC on a dual-drive H-gantry.
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - toc.follow
    - content.code.copy
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Glossary: glossary.md
  - Getting started: getting-started.md
  - The model: model.md
  - Node graph and API: graph.md
  - Scenario and parameters: scenario.md
  - Parameter reference: reference/parameters.md
  - Tools: tools.md
  - Live view: live-view.md
  - Tuning and the comparison matrix: tuning.md
  - Faults and guarantees: faults.md
  - Docker, ros2 run and multi-host: docker.md
  - Performance: performance.md
  - Writing a law: writing-a-law.md
  - Code layout: layout.md
