# Two commands do all set-up on a fresh clone: `make demo` and `make test`.
SHELL := /bin/bash
RUN := scripts/run.sh

.PHONY: bootstrap demo test lint unit bench clean

bootstrap:
	@bash scripts/bootstrap.sh

demo: bootstrap
	@ARCHIMEDE_SKIP_BOOTSTRAP=1 ./archimede demo --out out/demo

lint: bootstrap
	@ARCHIMEDE_SKIP_BOOTSTRAP=1 $(RUN) ruff check .

test: lint
	@ARCHIMEDE_SKIP_BOOTSTRAP=1 $(RUN) python -m pytest

bench: bootstrap
	@ARCHIMEDE_SKIP_BOOTSTRAP=1 $(RUN) python bench/run_all.py

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log .venv/.stamps/colcon
