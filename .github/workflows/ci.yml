# CI on a hosted runner: a stock Ubuntu kernel has CAN and vcan (in linux-modules-extra), so the
# HIL tier runs natively in a network namespace (no QEMU guest). The same `./hil test` as
# .ci/run; the README's test command.
name: ci
on:
  push:
  pull_request:
jobs:
  test:
    runs-on: ubuntu-24.04
    timeout-minutes: 90
    steps:
      - uses: actions/checkout@v4
      - name: vcan for the running kernel
        run: |
          sudo apt-get update -qq
          sudo apt-get install -y -qq "linux-modules-extra-$(uname -r)"
          sudo modprobe vcan
          sudo modprobe can_raw
      - name: ./hil test (root for network namespaces and SO_RCVBUFFORCE)
        env:
          CI: "true"
        run: sudo --preserve-env=CI ./hil test
      - name: test reports
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: test-reports
          path: results/test-reports/
