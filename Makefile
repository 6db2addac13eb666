# The two commands of the README: `make demo` and `make test`. Both set up what they need first
# and are safe to run again (setup is skipped when pyproject.toml has not changed).
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
SUDO   := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
TORCH  ?= torch==2.14.1 torchvision==0.29.1

.PHONY: setup demo demo-quick test test-slow lint bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@# torch 2.14.1 is a CUDA build: a venv without it needs about 7.5 GB more, so say so before pip runs out of disk.
	@$(PY) -c 'import torch' 2>/dev/null || tools/check_disk.sh $(VENV) 8
	@# Open3D's wheel links against libusb-1.0 (Debian package libusb-1.0-0).
	@ldconfig -p | grep -q 'libusb-1.0.so.0' || { $(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq libusb-1.0-0; }
	@[ -x $(PY) ] || python3 -m venv $(VENV)
	$(PY) -m pip install -q --no-cache-dir --upgrade pip
	$(PY) -m pip install -q --no-cache-dir $(TORCH)
	$(PY) -m pip install -q --no-cache-dir -e '.[dev,viz,cluster]'
	@touch $@

demo: setup
	$(VENV)/bin/plot-train demo --out runs/demo

demo-quick: setup
	$(VENV)/bin/plot-train demo --quick --out runs/demo-quick

test: setup
	$(PY) -m pytest -q

test-slow: setup
	$(PY) -m pytest -q -m slow

lint: setup
	$(VENV)/bin/ruff check plot_train models tests tools

clean:
	rm -rf runs build *.egg-info
