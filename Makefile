# Set-up on a fresh machine is part of every target: the environment is created when missing.
VENV   ?= .venv
PYTHON ?= python3
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DOCS_STAMP := $(VENV)/.docs-installed

.PHONY: train test lint docs bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	# The CPU build of torch first (a plain "torch" requirement would pull a CUDA build of several GB on Linux): the
	# wheel named +cpu where pip finds one (a local wheel house, a mirror), else PyTorch's CPU index, else any torch.
	$(PY) -m pip install -q "torch==2.13.0+cpu" \
		|| $(PY) -m pip install -q torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu \
		|| $(PY) -m pip install -q "torch>=2.3"
	$(PY) -m pip install -q -e ".[tests,plots,zoo]"
	touch $(STAMP)

train: $(STAMP)
	$(PY) scripts/train_cartpole.py

test: $(STAMP)
	$(PY) -m ruff check sb3_friq tests benchmarks scripts
	$(PY) -m pytest -q

# The documentation site (Sphinx, MyST, Read the Docs theme) into docs/_build/html; warnings are errors.
$(DOCS_STAMP): $(STAMP)
	$(PY) -m pip install -q -e ".[tests,plots,zoo,docs]"
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	$(PY) -m sphinx -W --keep-going -E -q -b html docs docs/_build/html
	@echo "docs: docs/_build/html/index.html"

lint: $(STAMP)
	$(PY) -m ruff check sb3_friq tests benchmarks scripts
	$(PY) -m ruff format --check sb3_friq tests benchmarks scripts

# Benchmarks print tables and write figures under benchmarks/results/ (about 4 hours on 2 cores, 3 of them
# benchmarks/run.py: 5 envs x 5 seeds x FRIQ and DQN/SAC; `.venv/bin/python benchmarks/run.py --quick` takes minutes).
bench: $(STAMP)
	$(PY) benchmarks/cartpole.py
	$(PY) benchmarks/paper_cartpole.py
	$(PY) benchmarks/paper_tables.py
	$(PY) benchmarks/run.py
	$(PY) benchmarks/speed.py
	$(PY) benchmarks/rule_base_growth.py

clean:
	rm -rf runs logs friq_cartpole.zip friq_cartpole_curve.png .pytest_cache docs/_build
