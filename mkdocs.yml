site_name: cgda
site_description: "Continuous Goal-Directed Actions: a simulated humanoid learns an action from a few demonstrations"
copyright: LGPL-2.1-or-later

docs_dir: docs
# the hook that renders the command-line reference lives beside the pages but is no page
exclude_docs: |
  hooks/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

hooks:
  - docs/hooks/cli_reference.py

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_root_heading: true
            show_source: false
            members_order: source
            filters: ["!^_"]
            separate_signature: true
            show_signature_annotations: true
            merge_init_into_class: true

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true  # a missing included file is an error, not an empty page

# with --strict every one of these warnings fails the build
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started:
      - Install: getting-started/install.md
      - First run: getting-started/first-run.md
      - Reading a run folder: getting-started/run-folder.md
  - Tutorial: tutorial.md
  - How it works: how-it-works.md
  - How-to guides:
      - Add a task: howto/add-a-task.md
      - Add a stage: howto/add-a-stage.md
      - Add a strategy: howto/add-a-strategy.md
      - Add an engine: howto/add-an-engine.md
      - Add a step: howto/add-a-step.md
      - Join sensors: howto/join-sensors.md
      - Plugins in a sweep: howto/plugins-in-a-sweep.md
      - Run a sweep: howto/run-a-sweep.md
      - Use Ray: howto/use-ray.md
  - Reference:
      - Command line: reference/cli.md
      - File formats: reference/formats.md
      - What the commands do: reference/commands.md
      - JSON contracts: reference/json.md
      - Outputs, errors and exit statuses: reference/outputs.md
      - Python API:
          - cgda.demonstrations: reference/api/demonstrations.md
          - cgda.dtw: reference/api/dtw.md
          - cgda.stages: reference/api/stages.md
          - cgda.selection: reference/api/selection.md
          - cgda.generalization: reference/api/generalization.md
          - cgda.recognition: reference/api/recognition.md
          - cgda.execution: reference/api/execution.md
          - cgda.tasks: reference/api/tasks.md
  - Results:
      - Block moving (DMF 2015): results/dmf-2015.md
      - Paint: results/paint.md
      - Iron: results/iron.md
      - OET in a changing world: results/oet.md
      - Recognition: results/recognition.md
      - Perception: results/perception.md
      - A world you can vary: results/world.md
      - Benchmarks: results/benchmarks.md
      - Reproduced, generated:
          - Block moving (DMF 2015): results/data/dmf-2015/results.md
          - OET in a changing world: results/data/oet-2018/results.md
          - Paint: results/data/paint/results.md
          - Recognition: results/data/recognition/results.md
  - Changelog: changelog.md
