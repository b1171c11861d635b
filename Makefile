# Two commands: `make run` opens the explorer, `make test` runs the whole test suite.
# Both install what is missing first (scripts/setup.sh is idempotent).
CARGO ?= cargo
export XDG_RUNTIME_DIR ?= /tmp/articulate-xdg

.PHONY: setup run test bench
setup:
	@scripts/setup.sh
	@mkdir -p $(XDG_RUNTIME_DIR) && chmod 700 $(XDG_RUNTIME_DIR)

run: setup
	$(CARGO) run -- explore

test: setup
	$(CARGO) test --no-fail-fast

bench: setup
	$(CARGO) run -- bench --json
