site_name: dockbench
site_description: >-
  Benchmark landing controllers for a VTOL UAV on a heaving offshore deck: common random
  JONSWAP scenarios, classical baselines and deep-RL agents, statistical reports and CI gating.
docs_dir: docs
site_dir: build/site  # build/ is ignored by git
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - tables
  - attr_list
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            extensions:
              - docs/griffe_extensions.py:PackageDirs
              - docs/griffe_extensions.py:SphinxRoles
            docstring_style: google
            docstring_options:
              # two parameters in dockbench.waves are array-likes without an annotation
              warn_missing_types: false
            show_source: false
            show_root_heading: false
            show_root_toc_entry: false
            heading_level: 2
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    # info, not warn: one docstring (KFMPCController) has "[z_w, z_w'](t + k dt)", which
    # Markdown reads as a link; set back to warn when that docstring no longer does
    unrecognized_links: info

exclude_docs: |
  griffe_extensions.py

not_in_nav: |
  github-actions.yml

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Suites and scenarios: suites.md
  - Controllers: controllers.md
  - DRL agents: agents.md
  - Reports: reports.md
  - Statistics: statistics.md
  - Gating CI: ci.md
  - Scaling out: scaling.md
  - Performance: performance.md
  - Python API: python-api.md
  - Security: security.md
  - API reference:
      - Overview: api/index.md
      - Core (dockbench):
          - dockbench.api: api/dockbench.api.md
          - dockbench.batch: api/dockbench.batch.md
          - dockbench.benchmark: api/dockbench.benchmark.md
          - dockbench.check: api/dockbench.check.md
          - dockbench.cli: api/dockbench.cli.md
          - dockbench.config: api/dockbench.config.md
          - dockbench.controller: api/dockbench.controller.md
          - dockbench.dynamics: api/dockbench.dynamics.md
          - dockbench.env: api/dockbench.env.md
          - dockbench.episode: api/dockbench.episode.md
          - dockbench.escape: api/dockbench.escape.md
          - dockbench.export: api/dockbench.export.md
          - dockbench.features: api/dockbench.features.md
          - dockbench.harness: api/dockbench.harness.md
          - dockbench.ids: api/dockbench.ids.md
          - dockbench.kernels: api/dockbench.kernels.md
          - dockbench.probe: api/dockbench.probe.md
          - dockbench.progress: api/dockbench.progress.md
          - dockbench.ranking: api/dockbench.ranking.md
          - dockbench.raybackend: api/dockbench.raybackend.md
          - dockbench.reference: api/dockbench.reference.md
          - dockbench.registry: api/dockbench.registry.md
          - dockbench.rowwise: api/dockbench.rowwise.md
          - dockbench.rundir: api/dockbench.rundir.md
          - dockbench.safeio: api/dockbench.safeio.md
          - dockbench.scenarios: api/dockbench.scenarios.md
          - dockbench.seastate: api/dockbench.seastate.md
          - dockbench.simulation: api/dockbench.simulation.md
          - dockbench.stats: api/dockbench.stats.md
          - dockbench.store: api/dockbench.store.md
          - dockbench.suites: api/dockbench.suites.md
          - dockbench.summary: api/dockbench.summary.md
          - dockbench.waves: api/dockbench.waves.md
      - Baselines (dockbench.baselines):
          - dockbench.baselines.batched: api/dockbench.baselines.batched.md
          - dockbench.baselines.kalman: api/dockbench.baselines.kalman.md
          - dockbench.baselines.kf_controllers: api/dockbench.baselines.kf_controllers.md
          - dockbench.baselines.lqr: api/dockbench.baselines.lqr.md
          - dockbench.baselines.models: api/dockbench.baselines.models.md
          - dockbench.baselines.mpc: api/dockbench.baselines.mpc.md
          - dockbench.baselines.observers: api/dockbench.baselines.observers.md
          - dockbench.baselines.options: api/dockbench.baselines.options.md
          - dockbench.baselines.oracle: api/dockbench.baselines.oracle.md
          - dockbench.baselines.pid: api/dockbench.baselines.pid.md
          - dockbench.baselines.qp: api/dockbench.baselines.qp.md
      - Agents (dockbench.agents):
          - dockbench.agents.algorithms: api/dockbench.agents.algorithms.md
          - dockbench.agents.cli: api/dockbench.agents.cli.md
          - dockbench.agents.evaluation: api/dockbench.agents.evaluation.md
          - dockbench.agents.export: api/dockbench.agents.export.md
          - dockbench.agents.network: api/dockbench.agents.network.md
          - dockbench.agents.policy: api/dockbench.agents.policy.md
          - dockbench.agents.policyfile: api/dockbench.agents.policyfile.md
          - dockbench.agents.presets: api/dockbench.agents.presets.md
          - dockbench.agents.spaces: api/dockbench.agents.spaces.md
          - dockbench.agents.train: api/dockbench.agents.train.md
      - Reports (dockbench.reports):
          - dockbench.reports: api/dockbench.reports.md
          - dockbench.reports.analysis: api/dockbench.reports.analysis.md
          - dockbench.reports.builder: api/dockbench.reports.builder.md
          - dockbench.reports.cli: api/dockbench.reports.cli.md
          - dockbench.reports.compare: api/dockbench.reports.compare.md
          - dockbench.reports.content: api/dockbench.reports.content.md
          - dockbench.reports.document: api/dockbench.reports.document.md
          - dockbench.reports.html: api/dockbench.reports.html.md
          - dockbench.reports.pdf: api/dockbench.reports.pdf.md
          - dockbench.reports.plots: api/dockbench.reports.plots.md
          - dockbench.reports.rundata: api/dockbench.reports.rundata.md
          - dockbench.reports.synthetic: api/dockbench.reports.synthetic.md
