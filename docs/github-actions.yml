# Example: gate your controller on dockbench in GitHub Actions.
# Copy to .github/workflows/dockbench.yml in your repository and adapt the controller and
# thresholds. The run's reports and the JUnit file are kept as artifacts.
name: dockbench
on: [push, pull_request]
jobs:
  landing-gate:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Install dockbench and your controller
        run: |
          # dockbench from its repository (replace the URL with the one you use); the CPU
          # build of torch (PyPI's Linux wheel is the multi-GB CUDA one)
          pip install --extra-index-url https://download.pytorch.org/whl/cpu \
            "dockbench[all] @ git+https://example.org/your-mirror/dockbench.git"
          pip install -e .
      - name: Run the offshore suite on your controller and the baselines
        run: |
          dockbench run --suite offshore --episodes 20 \
            --controllers mypkg.ctrl:MyController,kf-mpc,lqr --out run --no-progress
      - name: Gate
        run: |
          dockbench check run --thresholds thresholds.toml --junit junit.xml --format github
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: dockbench-run
          path: |
            run/report.html
            run/report.pdf
            run/summary.json
            junit.xml
