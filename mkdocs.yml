# The docs site: `make docs` builds it into site/, `make docs-serve` serves it. The guides live in docs/guide/;
# the home page and the quickstart include the README's own text, the architecture and changelog pages
# ARCHITECTURE.md and CHANGELOG.md, and "Your own agent" the example's README and code (pymdownx.snippets), so
# the site and the files cannot drift. The API reference is mkdocstrings' reading of the docstrings (griffe reads
# the source; nothing is imported).
site_name: PPMP benchmark harness
site_description: Deep RL with corrective feedback - reproduce, extend and stress PPMP
docs_dir: docs
theme:
  name: material
  palette:
    scheme: default
    primary: indigo
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - fenced_code
  - attr_list
  - toc:
      permalink: true
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
validation:
  # a link to a heading that is not there fails --strict too
  anchors: warn
nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Guides:
      - Install: guide/install.md
      - The CLI: guide/cli.md
      - Grids: guide/grids.md
      - Browsing runs: guide/browsing.md
      - Teaching (window, browser): guide/teaching.md
      - Teachers: guide/teachers.md
      - Reports and results records: guide/reports.md
      - Fidelity to the authors' code: guide/fidelity.md
      - Throughput: guide/throughput.md
      - Sensitivity study: guide/sensitivity.md
  - Your own agent: own-agent.md
  - Results:
      - Results and the claims: guide/results.md
      - The paper's claims: results/claims.md
      - "Claim 1: sample efficiency": results/claims/claim-1.md
      - "Claim 2: the predictor": results/claims/claim-2.md
      - "Claim 3: DDPG": results/claims/claim-3.md
      - "Claim 4: erroneous feedback": results/claims/claim-4.md
      - "Claim 5: D-COACH and errors": results/claims/claim-5.md
      - "Claim 6: N_Q and N_P": results/claims/claim-6.md
      - "Claim 7: the partial oracle": results/claims/claim-7.md
      - "Claim 8: feedback": results/claims/claim-8.md
      - "Beyond the paper: ppmp-bc": results/ppmp-bc.md
      - "The actor's health (actor_bc)": actor-bc/summary.md
  - API reference: reference/api.md
  - Architecture: architecture.md
  - Changelog: changelog.md
not_in_nav: |
  /authors-schedule.md
  /extensions/
  /fidelity/
  /results/
  /teachers/
  /actor-bc/
