# The documentation site: mkdocs build --strict (CI runs it in tests/test_docs.py; a broken link fails).
site_name: mjtrack
site_description: Aguiar & Hespanha (ACC 2003) position tracking of underactuated vehicles, checked against MuJoCo
docs_dir: docs
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
validation:
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn
nav:
  - Home: index.md
  - Results: results.md
  - Campaigns: campaign-results.md
  - Campaign files: campaigns.md
  - Falsification: falsification-results.md
  - Falsification files: falsification.md
  - Margins: margins-results.md
  - Margins files: margins.md
  - Scenarios: scenarios.md
  - Other controllers: controllers.md
  - Python API and Gymnasium: api.md
  - Videos and reports: outputs.md
  - Sampling: sampling.md
  - Speed: speed.md
  - Layout: layout.md
  - Adding a vehicle: adding-a-vehicle.md
  - Paper notes: paper-notes.md
  - Mutation testing: mutation.md
