# Example CI workflow (GitHub Actions): regenerate every campaign's report from the committed
# raw data and fail when a committed report differs from what the data and code produce.
# Copy to .github/workflows/ in a lab repository that commits raw/ and reports/.
name: aptmd reports
on:
  push:
  pull_request:
  schedule:
    - cron: "17 3 * * *"   # nightly, for new recordings pushed by the acquisition PC
jobs:
  check:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - run: sudo apt-get update && sudo apt-get install -y libpango-1.0-0 libpangoft2-1.0-0 fonts-dejavu-core
      - run: pip install uv && uv sync --locked
      - run: uv run aptmd run --check
