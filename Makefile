# Everything a fresh machine with Python 3.11+ needs: `make demo`, `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test bench install fast clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[all,test]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/rtkdr demo --out rtkdr-demo

test: $(STAMP)
	$(PY) -m pytest tests

# optional: the hot core modules compiled with mypyc (about 3.5 x, bit-identical; docs/architecture.md)
fast: $(STAMP)
	$(PY) -m pip install --quiet 'mypy>=1.10'
	$(PY) -m rtkdr.compiled build

bench: $(STAMP)
	$(PY) benchmarks/throughput.py
	$(PY) benchmarks/accuracy.py
	$(PY) benchmarks/robustness.py --jobs 2

clean:
	rm -rf $(VENV) rtkdr-demo src/rtkdr/_compiled src/*__mypyc.*
