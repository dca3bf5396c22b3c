# Two commands do all set-up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test bench bench-docs install browser clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/catadioptric demo --out out/demo
	$(VENV)/bin/catadioptric report --out out/demo

# The report's browser test needs Chromium and its driver (Debian's packages); installed
# here as root where missing (apt-get only reaches the package registries), else skipped.
browser:
	@if ! command -v chromium >/dev/null 2>&1 || ! command -v chromedriver >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing chromium and chromium-driver (Debian) for the browser test"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	      chromium chromium-driver >/dev/null) || echo "could not install chromium: the browser test will be skipped"; \
	  else echo "no chromium and not root: the browser test will be skipped"; fi; \
	fi

# two workers, each test file on one (its module fixtures computed once), slowest files
# first (tests/conftest.py); docs/testing.md says why
test: $(STAMP) browser
	$(PY) -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder

bench: $(STAMP)
	$(PY) -m benchmarks.run --out out/bench
	$(PY) -m benchmarks.ladder --out out/bench
	$(PY) -m benchmarks.sweep_bench --out out/bench
	$(PY) -m benchmarks.variance --out out/bench
	$(PY) -m benchmarks.device_sampler --out out/bench
	$(PY) -m benchmarks.full_transport --out out/bench
	$(PY) -m benchmarks.transport_ladder --out out/bench
	$(PY) -m benchmarks.transport_ladder --table out/bench/transport_ladder.json --out out/bench
	$(PY) -m benchmarks.transport_ladder --chart out/bench/transport_ladder.json out/bench/full_transport.json --out out/bench
	$(PY) -m benchmarks.seed_sets --out out/bench --scene pcb --res 32
	$(PY) -m benchmarks.seed_sets --out out/bench --scene brushed_aluminium --res 32
	$(PY) -m benchmarks.seed_sets --out out/bench --scene brushed_aluminium --res 96 --seeds 4
	$(PY) -m benchmarks.transport_events --out out/bench --sizes 32,48,96
	$(PY) -m benchmarks.light_tracer_events --out out/bench
	$(PY) -m benchmarks.light_tracer_seeds --out out/bench --res 32
	$(PY) -m benchmarks.design_budget --out out/bench
	$(PY) -m benchmarks.design_instances --out out/bench
	$(PY) -m benchmarks.design_instances --out out/bench --scenes brushed_aluminium+spread,pcb+spread --results design_instances_spread.json
	$(PY) -m benchmarks.calibration --out out/bench
	$(PY) -m benchmarks.render_rates --out out/bench

# docs/benchmarks.md from the benchmark JSON kept in benchmarks/results/
bench-docs: $(STAMP)
	$(PY) -m benchmarks.docs

clean:
	rm -rf $(VENV) out build *.egg-info
