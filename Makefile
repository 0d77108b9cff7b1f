# Thin front end over the CMake presets. `make demo` and `make test` work on a fresh Debian 12
# machine as root: both install what is missing, configure and build first.
JOBS ?= $(shell nproc)
DEMO_IN  ?= examples/spot.obj
DEMO_OUT ?= out/spot.ply
# Until a trained model ships, the demo runs a tiny random model: it exercises every stage, and its
# output is noise, not an artist mesh.
DEMO_MODEL ?= out/tiny-random.mmw
# Tests build with warnings as errors.
TEST_PRESET := ci

.PHONY: deps build demo test test-asan clean

deps:
	bash cmake/install-deps.sh

build: deps
	cmake --preset release
	cmake --build --preset release -j $(JOBS)

demo: build
	mkdir -p $(dir $(DEMO_OUT)) $(dir $(DEMO_MODEL))
	test -f $(DEMO_MODEL) || ./build/release/meshmosaic-weights random --preset tiny --seed 1 $(DEMO_MODEL)
	./build/release/meshmosaic $(DEMO_IN) $(DEMO_OUT) --model $(DEMO_MODEL) --grammar --max-patch-tokens 4000 --report out/report.json

test: deps
	cmake --preset $(TEST_PRESET)
	cmake --build --preset $(TEST_PRESET) -j $(JOBS)
	ctest --preset $(TEST_PRESET) -j $(JOBS)
	$(MAKE) test-asan

test-asan: deps
	cmake --preset asan
	cmake --build --preset asan -j $(JOBS)
	ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 UBSAN_OPTIONS=print_stacktrace=1 \
	  ctest --preset asan -j $(JOBS)

clean:
	rm -rf build out
