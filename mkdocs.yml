site_name: homa_jax
site_description: Differentiable orbit propagation and trajectory optimisation in JAX
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  font: false            # no web fonts: the site builds and reads offline
  features: [navigation.sections, content.code.copy]
markdown_extensions:
  - admonition
  - tables
  - toc: {permalink: true}
  - pymdownx.arithmatex: {generic: true}
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets: {base_path: ["."], check_paths: true}
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Conventions: conventions.md
  - Propagators:
      - Two-body (Kepler): propagators/kepler.md
      - Adaptive (diffrax): propagators/adaptive.md
      - Batched fixed-step: propagators/batch.md
      - SGP4: propagators/sgp4.md
  - Solvers:
      - ODE solvers: solvers/ode.md
      - Lambert (Izzo): solvers/lambert.md
      - Lambert in a force model: solvers/lambert_perturbed.md
      - Rendezvous optimiser: solvers/rendezvous.md
  - Examples:
      - 01 Orbit analysis: examples/01_orbit_analysis.md
      - 02 Anomalies: examples/02_anomalies.md
      - 03 Ground track: examples/03_ground_track.md
      - 04 Geosynchronous tracks: examples/04_geosynchronous_tracks.md
      - 05 Propagators compared: examples/05_compare_propagators.md
      - 06 SGP4, IRIDIUM 162: examples/06_sgp4_iridium162.md
      - 07 Rendezvous, HOMA Table 1: examples/07_rendezvous_table1.md
      - 08 Drag sensitivity: examples/08_drag_sensitivity.md
      - 09 Rendezvous in J2: examples/09_rendezvous_perturbed.md
      - 10 Covariance of a population: examples/10_population_covariance.md
  - API reference:
      - Elements, anomalies, bodies: api/elements.md
      - Time and frames: api/time_frames.md
      - Propagation: api/propagation.md
      - Lambert: api/lambert.md
      - Rendezvous: api/rendezvous.md
      - SGP4 and TLE: api/sgp4.md
      - Files and figures: api/files_figures.md
      - Compiled calls: api/compiled.md
