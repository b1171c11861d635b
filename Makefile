# Two commands: `make run` opens the explorer, `make test` runs the whole test suite.
# Both install what is missing first (scripts/setup.sh is idempotent).
CARGO ?= cargo
export XDG_RUNTIME_DIR ?= /tmp/articulate-xdg

.PHONY: setup run test bench figures python
setup:
	@scripts/setup.sh
	@mkdir -p $(XDG_RUNTIME_DIR) && chmod 700 $(XDG_RUNTIME_DIR)

run: setup
	$(CARGO) run -- explore

test: python
	$(CARGO) test --no-fail-fast
	.venv/bin/python -m pytest -q python/tests

# The Python package (python/, PyO3 + maturin) built and installed into .venv, editable.
python: setup
	cd python && VIRTUAL_ENV=$(CURDIR)/.venv $(CURDIR)/.venv/bin/maturin develop --quiet

bench: setup
	$(CARGO) run -- bench --json

# The figures of docs/results/ from the committed results (installs matplotlib into .venv once).
figures: setup
	@.venv/bin/python -c 'import matplotlib' 2>/dev/null || .venv/bin/python -m pip install -q matplotlib
	.venv/bin/python scripts/figures.py paper --out docs/results/figures
	.venv/bin/python scripts/figures.py fitted --runs docs/results/runs/fitted-gp-portable --out docs/results/figures
	.venv/bin/python scripts/figures.py scaling door docs/results/runs/door-scaling-faithful docs/results/runs/door-scaling-paper-plus
	.venv/bin/python scripts/figures.py continual docs/results/runs/continual-extra10-pool3 docs/results/runs/continual-pool3 --labels "closed loop, extra10.toml" "closed loop, continual.toml" --out docs/results/figures/continual-current
