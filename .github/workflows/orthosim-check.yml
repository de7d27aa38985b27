# Headless simulation checks on every pull request: install orthosim with the README's command and run
# the quick suite (sims/suites/quick.toml, under 30 s of simulation), uploading the JUnit report.
# Exit status of `orthosim check`: 0 every threshold held, 1 a threshold failed or a run went unstable,
# 2 bad suite or scenario input. See docs/check.md. (Not yet run on GitHub: written without network.)
name: orthosim check

on:
  pull_request:
  push:
    branches: [main]
  workflow_dispatch:

jobs:
  quick-suite:
    runs-on: ubuntu-latest
    timeout-minutes: 30
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"

      - name: Install (the README's command; compiles the MuJoCo plugin)
        run: |
          python -m pip install --upgrade pip
          pip install ".[test]"

      - name: orthosim check quick
        run: orthosim check quick --junit junit.xml --out runs/check

      - name: Upload the JUnit report and the summary
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: orthosim-check-quick
          path: |
            junit.xml
            runs/check/check.json
          if-no-files-found: warn
