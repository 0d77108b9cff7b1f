# Thin front end over the CMake presets. `make demo` and `make test` work on a fresh Debian 12
# machine as root: both install what is missing, configure and build first.
JOBS ?= $(shell nproc)
DEMO_IN  ?= examples/spot.obj
DEMO_OUT ?= out/spot.ply
# The demo runs the built-in demo model (models/demo.mmw, docs/demo-model.md); DEMO_MODEL=FILE.mmw
# runs another one.
DEMO_MODEL ?=
# Tests build with warnings as errors.
TEST_PRESET := ci
# Seconds each fuzz target runs in `make test` (docs/fuzzing.md).
FUZZ_SECONDS ?= 20

.PHONY: deps build demo test test-sanitize test-asan fuzz clean

deps:
	bash cmake/install-deps.sh

build: deps
	cmake --preset release
	cmake --build --preset release -j $(JOBS)

demo: build
	mkdir -p $(dir $(DEMO_OUT))
	./build/release/meshmosaic $(DEMO_IN) $(DEMO_OUT) $(if $(DEMO_MODEL),--model $(DEMO_MODEL)) --report out/report.json

test: deps
	cmake --preset $(TEST_PRESET)
	cmake --build --preset $(TEST_PRESET) -j $(JOBS)
	ctest --preset $(TEST_PRESET) -j $(JOBS)
	$(MAKE) test-sanitize

# One clang build with ASan + UBSan serves both the unit tests under the sanitizers and the fuzz
# targets, each run for FUZZ_SECONDS (a crash, leak, timeout or memory excess fails it).
test-sanitize: deps
	cmake --preset fuzz -DMESHMOSAIC_FUZZ_SECONDS=$(FUZZ_SECONDS)
	cmake --build --preset fuzz -j $(JOBS)
	ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 UBSAN_OPTIONS=print_stacktrace=1 \
	  ctest --preset fuzz -j $(JOBS)

# A longer campaign on one target, e.g. `make fuzz FUZZ_TARGET=ply FUZZ_SECONDS=3600` (docs/fuzzing.md).
FUZZ_TARGET ?= ply
fuzz: deps
	cmake --preset fuzz
	cmake --build --preset fuzz -j $(JOBS) --target fuzz_$(FUZZ_TARGET)
	OMP_NUM_THREADS=1 bash tests/fuzz/run.sh build/fuzz/tests/fuzz_$(FUZZ_TARGET) $(FUZZ_TARGET) $(FUZZ_SECONDS) build/fuzz/fuzz

# The same unit tests under g++'s sanitizers (not part of `make test`).
test-asan: deps
	cmake --preset asan
	cmake --build --preset asan -j $(JOBS)
	ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 UBSAN_OPTIONS=print_stacktrace=1 \
	  ctest --preset asan -j $(JOBS)

clean:
	rm -rf build out
