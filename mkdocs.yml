site_name: antleg
site_description: Browser visualizer, IK and teleop for a four-DoF parallel robot leg
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
# Pages not listed here are still built; mkdocs reports them at info level only.
nav:
  - Home: index.md
  - The mechanism: concepts.md
  - The app: app.md
  - Command line: cli.md
  - The leg file: leg-file.md
  - Workspace: workspace.md
  - Hardware and safety: hardware.md
  - Firmware: firmware.md
  - Hexapod: hexapod.md
  - Physics: physics.md
  - Studies: study.md
  - Flight logs: logging.md
  - Live in Foxglove: foxglove.md
  - Benchmarks: benchmarks.md
  - Architecture: architecture.md
