# Read the Docs build of the documentation site (as sb3-contrib publishes its docs); locally: make docs.
version: 2

build:
  os: ubuntu-24.04
  tools:
    python: "3.11"
  jobs:
    # The CPU build of torch first: a plain "torch" requirement would pull a CUDA build of several GB.
    pre_install:
      - pip install torch --index-url https://download.pytorch.org/whl/cpu

sphinx:
  configuration: docs/conf.py
  fail_on_warning: true

python:
  install:
    - method: pip
      path: .
      extra_requirements:
        - docs
