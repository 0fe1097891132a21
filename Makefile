# A thin front: CMake builds the daemon, pip installs the host tool into .venv. Every target is idempotent.
.DEFAULT_GOAL := all
.PHONY: all deps build venv test test-all soak unit integration golden lint test-vm test-rig gpio-v2 test-platforms deb test-deb test-deb-arm64 demo bench fuzz install clean

BUILD     ?= build
VENV      ?= .venv
PY        := $(VENV)/bin/python
CMAKE_FLAGS ?=
DEMO_DIR  ?= /tmp/ranged-demo
# CI builds with warnings as errors.
ifeq ($(CI),true)
CMAKE_FLAGS += -DRANGED_WERROR=ON
endif

all: build venv

deps: $(BUILD)/.deps-ok

$(BUILD)/.deps-ok: tools/install-deps
	@tools/install-deps
	@mkdir -p $(BUILD) && touch $@

$(BUILD)/build.ninja: $(BUILD)/.deps-ok firmware/CMakeLists.txt
	cmake -S firmware -B $(BUILD) -G Ninja $(CMAKE_FLAGS)

build: $(BUILD)/build.ninja
	@cmake --build $(BUILD)

venv: $(VENV)/.installed

$(VENV)/.installed: host/pyproject.toml $(BUILD)/.deps-ok
	@test -x $(PY) || python3 -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --disable-pip-version-check -e 'host[test]'
	@touch $@

unit: build
	cd $(BUILD) && ctest --output-on-failure

lint: venv
	$(VENV)/bin/ruff check --config host/pyproject.toml host tests/integration tests/support tests/vm tools

# Two workers (pytest-xdist): the tests are CPU-bound on one core each (rendering, the daemon), and each
# picks its own ports and folders. INTEGRATION_WORKERS=0 runs them in one process.
INTEGRATION_WORKERS ?= 2
integration: all
	$(VENV)/bin/pytest -q -n $(INTEGRATION_WORKERS) -c host/pyproject.toml --rootdir . tests/integration

# The golden records (tests/data/golden) are rewritten only by this explicit command, after a change meant to
# alter the records; review the diff before committing it.
golden: all
	RANGED_UPDATE_GOLDEN=1 $(VENV)/bin/pytest -q -c host/pyproject.toml --rootdir . tests/integration/test_golden.py
	@git --no-pager diff --stat -- tests/data/golden || true

# Tests that need kernel drivers this machine lacks (vivid, the virtual camera) run in a VM that boots
# (the whole suite takes about 1000 s under emulation, over vm.py's default limit of 900 s)
# Debian's kernel on a debootstrap root with systemd as PID 1 (tools/vm/vm.py).
VM_DATA := $(BUILD)/vm/data
test-vm: all $(VM_DATA)/approach/.ok $(VM_DATA)/approach15/.ok $(VM_DATA)/stereo/.ok
	$(PY) tools/vm/vm.py run --timeout-s 1800 --junit $(BUILD)/vm/out/junit.xml -- $(VENV)/bin/pytest -q -c host/pyproject.toml \
	    --rootdir . -p no:cacheprovider --durations=12 --junitxml=$(BUILD)/vm/out/junit.xml tests/vm
test-rig: test-vm

# The libgpiod v2 backend (trixie's API), compiled and unit-tested here against libgpiod 2.2 built from
# the PyPI gpiod sdist's C sources: bookworm packages only libgpiod 1.6.
GPIOD2 := $(abspath $(BUILD))/libgpiod2
# The build is logged to build-gpiod2.log and runs niced: make test runs it beside the integration tests.
gpio-v2: all
	@tools/build-libgpiod2 $(GPIOD2) $(VENV)/bin/pip
	@test -f $(BUILD)-gpiod2/build.ninja || PKG_CONFIG_PATH=$(GPIOD2)/lib/pkgconfig \
	    cmake -S firmware -B $(BUILD)-gpiod2 -G Ninja -DRANGED_BENCH=OFF $(CMAKE_FLAGS) > $(BUILD)-gpiod2.log
	@nice -n 10 cmake --build $(BUILD)-gpiod2 >> $(BUILD)-gpiod2.log 2>&1 || { tail -40 $(BUILD)-gpiod2.log; exit 1; }
	@cd $(BUILD)-gpiod2 && ctest --output-on-failure -Q && echo "gpio-v2: the libgpiod 2.2 build passes its unit tests"

# Recordings for the VM's tests, rendered here: rendering under emulation would be slow.
$(VM_DATA)/approach/.ok: host/rangecfg/synth.py
	$(VENV)/bin/rangecfg synth approach -o $(VM_DATA)/approach
	@touch $@
# The same approach at 15 fps: the GPIO tests need its states, not its rate, and the emulator processes
# half the frames in half the time.
$(VM_DATA)/approach15/.ok: host/rangecfg/synth.py host/rangecfg/cli.py
	$(VENV)/bin/rangecfg synth approach --fps 15 -o $(VM_DATA)/approach15
	@touch $@
# Its stereo calibration (640x480 per side) serves the two live vivid cameras.
$(VM_DATA)/stereo/.ok: host/rangecfg/synth.py
	$(VENV)/bin/rangecfg synth stereo-approach --frames 2 -o $(VM_DATA)/stereo
	@touch $@

# make test (and .ci/run) is kept under 25 minutes on two cores: the unit tests, the linter, the integration
# suite and the libgpiod 2 build. The long suites have their own targets, and make test-all runs them all:
# the VM with real kernel drivers (about 15 minutes under software emulation, more on a loaded host), the
# other platforms, the package install and the memory soak.
test: all
	@$(MAKE) --no-print-directory unit
	@$(MAKE) --no-print-directory lint
	@$(MAKE) --no-print-directory -j2 integration gpio-v2

test-all: test
	@$(MAKE) --no-print-directory test-vm
	@$(MAKE) --no-print-directory test-platforms
	@$(MAKE) --no-print-directory test-deb
	@$(MAKE) --no-print-directory test-deb-arm64
	@$(MAKE) --no-print-directory soak

demo: all
	$(PY) tools/demo.py --build $(BUILD) --dir $(DEMO_DIR)

# The counting peers (supervision's LineZone with ByteTrack, from PyPI) live in the bench's own environment,
# never in the product's .venv.
BENCH_VENV := .venv-bench
BENCH_PEERS := supervision==0.33.4 trackers==2.6.1

$(BENCH_VENV)/.installed: Makefile
	python3 -m venv $(BENCH_VENV)
	$(BENCH_VENV)/bin/pip install -q $(BENCH_PEERS)
	touch $@

bench: all $(BENCH_VENV)/.installed
	$(PY) tools/bench.py --build $(BUILD)

# make test-platforms: the daemon built and unit-tested in debootstrap roots of other releases
# (trixie: OpenCV 4.10, libgpiod 2.2, libcamera 0.4); roots are cached in /var/cache/ranged-platforms.
test-platforms:
	@tools/install-deps debootstrap
	python3 tools/platforms.py

# make deb: build/deb/ranged_VERSION_ARCH.deb and rangecfg_VERSION_all.deb with debhelper (debian/, the
# daemon from the same CMake install rules). make deb ARCH=arm64: the daemon's package cross-built in make
# test-platforms' bookworm-arm64 root (tools/deb_cross.py; made there when cold).
ARCH ?= $(shell dpkg --print-architecture)
deb: $(BUILD)/.deps-ok
ifeq ($(ARCH),$(shell dpkg --print-architecture))
	@tools/install-deps debhelper dh-python python3-pip python3-setuptools python3-wheel
	debian/rules clean > /dev/null
	nice -n 10 debian/rules binary
else
	@tools/install-deps debootstrap
	nice -n 10 python3 tools/deb_cross.py --arch $(ARCH)
endif
	@ls build/deb/*.deb

# make test-deb: both packages installed into a clean bookworm root (debootstrap, cached) and checked there.
test-deb: deb
	@tools/install-deps debootstrap
	python3 tools/deb_install_test.py

# make test-deb-arm64: the cross-built package installed into a copy-on-write overlay of the bookworm-arm64
# root (multiarch) and its daemon run under qemu-user.
test-deb-arm64:
	@$(MAKE) --no-print-directory deb ARCH=arm64
	python3 tools/deb_install_test.py --arch arm64

# make install DESTDIR=/tmp/stage: the daemon, units, sysusers/tmpfiles, udev rules, config and docs.
PREFIX ?= /usr
install: build
	DESTDIR=$(DESTDIR) cmake --install $(BUILD) --prefix $(PREFIX)

FUZZ_SECONDS ?= 600
FLOOD_FRAMES ?= 100000
# Four libFuzzer targets (ASan, UBSan), FUZZ_SECONDS each: the Modbus request handler, the config loader,
# the state folder's readers and the web page's write bodies; then the flood of the running server.
fuzz: all
	@tools/install-deps clang-14 libclang-rt-14-dev
	CXX=clang++-14 cmake -S firmware -B $(BUILD)-fuzz -G Ninja -DRANGED_FUZZ=ON -DRANGED_TESTS=OFF -DRANGED_BENCH=OFF
	cmake --build $(BUILD)-fuzz --target ranged_fuzz_modbus ranged_fuzz_config ranged_fuzz_state ranged_fuzz_http
	@mkdir -p $(BUILD)-fuzz/corpus $(BUILD)-fuzz/corpus-config $(BUILD)-fuzz/corpus-state $(BUILD)-fuzz/corpus-http
	$(BUILD)-fuzz/ranged_fuzz_modbus -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 -artifact_prefix=$(BUILD)-fuzz/ \
	    $(BUILD)-fuzz/corpus firmware/fuzz/corpus
	$(BUILD)-fuzz/ranged_fuzz_config -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 \
	    -artifact_prefix=$(BUILD)-fuzz/config- $(BUILD)-fuzz/corpus-config firmware/fuzz/corpus-config
	$(BUILD)-fuzz/ranged_fuzz_state -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 \
	    -artifact_prefix=$(BUILD)-fuzz/state- $(BUILD)-fuzz/corpus-state firmware/fuzz/corpus-state
	$(BUILD)-fuzz/ranged_fuzz_http -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 \
	    -artifact_prefix=$(BUILD)-fuzz/http- $(BUILD)-fuzz/corpus-http firmware/fuzz/corpus-http
	$(PY) tools/modbus_flood.py --build $(BUILD) --frames $(FLOOD_FRAMES)

# make soak (not in make test; in make test-all): SOAK_FRAMES frames of a short recording played in a loop as
# fast as the machine goes, resident memory against frames, and the slope (tools/soak.py).
SOAK_FRAMES ?= 1000000
soak: all
	$(PY) tools/soak.py --build $(BUILD) --frames $(SOAK_FRAMES)
	$(PY) tools/soak.py --build $(BUILD) --frames $(SOAK_FRAMES) --motion

clean:
	rm -rf $(BUILD) $(BUILD)-fuzz
