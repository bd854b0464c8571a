# Two commands on a fresh machine: `make demo` and `make test`.
# Both create .venv if missing and install everything the project needs.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip --disable-pip-version-check -q
STAMP  := $(VENV)/.installed
DEMO   := demo-out
# The Waymo protos' wheel pins numpy 1.23.5 / tensorflow 2.13 (stale), so it goes in without deps.
WAYMO  := waymo-open-dataset-tf-2-12-0==1.6.7

# PyTorch only runs examples/train_torch.py in the tests (exactly this CPU build: it lies on
# this machine kind's disk; any other spelling pulls a multi-GB CUDA build).
TORCH  := torch==2.13.0
TORCH_STAMP := $(VENV)/.torch

.PHONY: install demo test bench docs clean

install: $(STAMP)

$(STAMP): pyproject.toml Makefile
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip
	$(PIP) install -e '.[test]'
	$(PIP) install --no-deps $(WAYMO)
	$(PY) -c "import waymo_open_dataset.protos.scenario_pb2, wayhome_prep" 
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m wayhome_prep.demo $(DEMO)

$(TORCH_STAMP): $(STAMP)
	$(PIP) install '$(TORCH)' || echo "note: $(TORCH) is not installable here; the PyTorch example test will be skipped"
	touch $(TORCH_STAMP)

test: $(STAMP) $(TORCH_STAMP)
	$(PY) -m pytest -q -p no:cacheprovider

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

docs: $(STAMP)
	$(PY) -m wayhome_prep.docgen

clean:
	rm -rf $(VENV) $(DEMO) build *.egg-info
