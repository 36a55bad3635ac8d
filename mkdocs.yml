# The docs site: `mkdocs build --strict` (tests/meta/test_docs_build.py runs it in CI), so a broken
# link, a missing page or a docstring the API reference cannot render fails the build.
site_name: rigd
site_description: Real-time controller daemon for the Feedback 33-230 coupled-tank rig
docs_dir: docs
site_dir: build/site
strict: true
theme:
  name: mkdocs
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Using rigd:
      - Command line: cli.md
      - Configuration: configuration.md
      - Operation: operation.md
      - Logging and analysis: logging.md
      - Drivers: drivers.md
      - Firmware: firmware.md
      - Link faults: link-faults.md
      - Safety: safety.md
      - Service: service.md
      - Real time: realtime.md
      - Studies: studies.md
  - Control:
      - The paper: paper.md
      - Controllers: controllers.md
      - Coupling valve: coupling.md
      - Reproduction: reproduction.md
      - Reproduction report: reproduction/REPORT.md
  - Study reports:
      - Robustness: studies/robustness.md
      - Robustness report: studies/robustness/REPORT.md
      - ABLSMC choices: studies/ablsmc-choices/REPORT.md
      - ABLSMC choices (nominal): studies/ablsmc-choices-nominal/REPORT.md
      - Tuning ABLSMC: studies/tune-ablsmc/TUNE.md
  - Development:
      - Contributing: contributing.md
      - The compiled tick: compiled.md
  - API reference:
      - rigd.logs: reference/logs.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            docstring_style: sphinx
