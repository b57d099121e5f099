cmake_minimum_required(VERSION 3.25)
project(bh07 VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_C_STANDARD 99)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(BH07_BUILD_TESTS "Build the test suite" ON)
option(BH07_BUILD_EXAMPLES "Build the examples" ON)
option(BH07_BUILD_TOOLS "Build bh07-convert" ON)
option(BH07_WERROR "Treat warnings as errors" OFF)
option(BH07_AVX2_KERNELS "Compile the AVX2+FMA kernel path (chosen at run time)" ON)
option(BH07_FUZZ "Build the libFuzzer harnesses (clang; instruments every target)" OFF)
set(BH07_SANITIZE "" CACHE STRING "Sanitizers for every target, e.g. address,undefined or thread")

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(Eigen3 3.4 QUIET NO_MODULE)
if(NOT TARGET Eigen3::Eigen)
  message(FATAL_ERROR "bh07 needs Eigen >= 3.4 (Debian: apt-get install -y libeigen3-dev)")
endif()
find_package(CXSparse REQUIRED)
find_package(Utf8proc REQUIRED)
find_package(Threads REQUIRED)

set(BH07_WARNINGS -Wall -Wextra)
if(BH07_WERROR)
  list(APPEND BH07_WARNINGS -Werror)
endif()
if(BH07_SANITIZE)
  set(bh07_sanitizers ${BH07_SANITIZE})
  # GCC leaves float-to-integer overflow out of "undefined" (clang's fuzzers found one such cast
  # of a file's number): ask for it by name.
  if(BH07_SANITIZE MATCHES "undefined")
    string(APPEND bh07_sanitizers ",float-cast-overflow")
  endif()
  add_compile_options(-fsanitize=${bh07_sanitizers} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${bh07_sanitizers})
endif()
if(BH07_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "BH07_FUZZ needs clang (CC=clang CXX=clang++)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

# ---------------------------------------------------------------------------------- library
include(cmake/kernel_sources.cmake)
set(BH07_SOURCES
  ${BH07_KERNEL_SOURCES}
  src/format/gguf.cpp
  src/core/block_mask.cpp
  src/text/utf8.cpp
  src/text/pretokenize.cpp
  src/text/tokenizer.cpp
  src/model/hparams.cpp
  src/model/weights.cpp
  src/model/tensor_names.cpp
  src/model/model.cpp
  src/model/embodiment.cpp
  src/model/embodiment_file.cpp
  src/model/image_preprocess.cpp
  src/model/vision.cpp
  src/model/heads.cpp
  src/model/mpg.cpp
  src/model/mot.cpp
  src/session/session.cpp
  src/session/chunker.cpp
  src/session/work_estimate.cpp
  src/api/bh07_api.cpp
  src/api/bh07_embodiment_api.cpp
  src/api/bh07_chunker_api.cpp
)

# One object library feeds both the shared and the static library.
add_library(bh07_objects OBJECT ${BH07_SOURCES})
target_include_directories(bh07_objects PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/src>)
target_link_libraries(bh07_objects PUBLIC Eigen3::Eigen CXSparse::CXSparse Utf8proc::Utf8proc
  Threads::Threads)
target_compile_options(bh07_objects PRIVATE ${BH07_WARNINGS})
target_compile_definitions(bh07_objects PRIVATE BH07_BUILD BH07_VERSION_STRING="${PROJECT_VERSION}")
set_target_properties(bh07_objects PROPERTIES POSITION_INDEPENDENT_CODE ON
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
bh07_kernel_flags(bh07_objects "" ${BH07_AVX2_KERNELS})

add_library(bh07 SHARED $<TARGET_OBJECTS:bh07_objects>)
add_library(bh07_static STATIC $<TARGET_OBJECTS:bh07_objects>)
foreach(t bh07 bh07_static)
  target_include_directories(${t} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(${t} PRIVATE CXSparse::CXSparse Utf8proc::Utf8proc Threads::Threads)
endforeach()
# SOVERSION is the C ABI version, read from the header, so the two can never disagree.
file(STRINGS include/bh07.h BH07_ABI_LINE REGEX "^#define BH07_ABI_VERSION [0-9]+")
string(REGEX REPLACE ".* ([0-9]+)$" "\\1" BH07_ABI_VERSION "${BH07_ABI_LINE}")
if(NOT BH07_ABI_VERSION MATCHES "^[0-9]+$")
  message(FATAL_ERROR "cannot read BH07_ABI_VERSION from include/bh07.h")
endif()
set_target_properties(bh07 PROPERTIES VERSION ${BH07_ABI_VERSION}.${PROJECT_VERSION}
  SOVERSION ${BH07_ABI_VERSION} CXX_VISIBILITY_PRESET hidden)
# Only bh07_* leaves the shared library: the version script also hides what static libraries
# (libstdc++ pieces, CXSparse) would otherwise re-export.
target_link_options(bh07 PRIVATE "-Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/cmake/bh07.map"
  "-Wl,--exclude-libs,ALL")
set_target_properties(bh07_static PROPERTIES OUTPUT_NAME bh07)
# A C-only consumer links the static library with its C linker, which knows nothing of C++:
# the C++ runtime and libm belong in the static library's link interface (and in bh07.pc's
# Libs.private). GCC and clang on Linux both use libstdc++ unless told otherwise.
set(BH07_CXX_RUNTIME stdc++ CACHE STRING "C++ runtime library a static consumer links (libc++: c++)")
target_link_libraries(bh07_static INTERFACE ${BH07_CXX_RUNTIME} m)
add_library(bh07::bh07 ALIAS bh07)
add_library(bh07::bh07_static ALIAS bh07_static)

# ---------------------------------------------------------------------------------- trainer
# libbh07_train: the trainer (src/train/, include/bh07_train.h), its own shared and static
# library over the runtime's objects; libbh07 itself does not change.
set(BH07_TRAIN_SOURCES
  src/train/gemm.cpp
  src/train/layers.cpp
  src/train/losses.cpp
  src/train/optimizer.cpp
  src/train/mot_block.cpp
  src/train/heads.cpp
  src/train/vision.cpp
  src/train/resampler.cpp
  src/train/policy_step.cpp
  src/train/param_store.cpp
  src/train/trainer.cpp
  src/train/state_file.cpp
  src/train/export.cpp
  src/train/checkpoint_dir.cpp
  src/train/train_api.cpp
  src/train/norm_stats.cpp
  # official-layout checkpoint directories: the converter's readers (JSON by nlohmann/json)
  src/tools/checkpoint.cpp
  src/tools/safetensors.cpp src/tools/mapped_file.cpp
  src/tools/json.cpp
)
find_package(nlohmann_json 3.10 QUIET)
if(NOT TARGET nlohmann_json::nlohmann_json)
  message(FATAL_ERROR "bh07's trainer and tools need nlohmann/json (Debian: apt-get install -y nlohmann-json3-dev)")
endif()
add_library(bh07_train_objects OBJECT ${BH07_TRAIN_SOURCES})
target_link_libraries(bh07_train_objects PUBLIC bh07_objects PRIVATE nlohmann_json::nlohmann_json)
target_compile_options(bh07_train_objects PRIVATE ${BH07_WARNINGS})
target_compile_definitions(bh07_train_objects PRIVATE BH07_BUILD)
if(BH07_AVX2_KERNELS AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64")
  target_sources(bh07_train_objects PRIVATE src/train/gemm_avx2.cpp src/train/gemm_avx512.cpp)
  set_source_files_properties(src/train/gemm_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
  # GCC 12 warns inside its own AVX-512 intrinsics as Eigen uses them (_mm512_undefined_ps is
  # "__m512 __Y = __Y"): a false (maybe-)uninitialized, in the header, not in our code
  set_source_files_properties(src/train/gemm_avx512.cpp PROPERTIES
    COMPILE_OPTIONS "-mavx2;-mfma;-mavx512f;-mavx512bw;-mavx512vl;-mavx512dq;$<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>;$<$<CXX_COMPILER_ID:GNU>:-Wno-uninitialized>")
  target_compile_definitions(bh07_train_objects PRIVATE BH07_HAVE_AVX2_TU BH07_HAVE_AVX512_TU)
endif()
set_target_properties(bh07_train_objects PROPERTIES POSITION_INDEPENDENT_CODE ON
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
add_library(bh07_train SHARED $<TARGET_OBJECTS:bh07_train_objects> $<TARGET_OBJECTS:bh07_objects>)
add_library(bh07_train_static STATIC $<TARGET_OBJECTS:bh07_train_objects> $<TARGET_OBJECTS:bh07_objects>)
foreach(t bh07_train bh07_train_static)
  target_include_directories(${t} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(${t} PRIVATE CXSparse::CXSparse Utf8proc::Utf8proc Threads::Threads)
endforeach()
target_link_libraries(bh07_train_static INTERFACE ${BH07_CXX_RUNTIME} m)
set_target_properties(bh07_train PROPERTIES VERSION ${BH07_ABI_VERSION}.${PROJECT_VERSION}
  SOVERSION ${BH07_ABI_VERSION} CXX_VISIBILITY_PRESET hidden)
set_target_properties(bh07_train_static PROPERTIES OUTPUT_NAME bh07_train)
# Only the trainer's calls leave libbh07_train (not the runtime's bh07_* it carries inside).
target_link_options(bh07_train PRIVATE
  "-Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/cmake/bh07_train.map" "-Wl,--exclude-libs,ALL")
install(TARGETS bh07_train bh07_train_static
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(FILES include/bh07_train.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
if(BH07_BUILD_TOOLS)
  add_executable(bh07-train src/train/cli_main.cpp src/train/kv_file.cpp)
  target_include_directories(bh07-train PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(bh07-train PRIVATE bh07_train bh07)
  target_compile_options(bh07-train PRIVATE ${BH07_WARNINGS})
  install(TARGETS bh07-train RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  # Recorded demonstrations in HDF5 (robomimic / LIBERO layout): bh07-train's reader only; the
  # libraries never depend on HDF5.
  option(BH07_HDF5 "bh07-train reads HDF5 datasets (Debian: libhdf5-dev)" ON)
  if(BH07_HDF5)
    find_package(HDF5 COMPONENTS C)
  endif()
  if(HDF5_FOUND)
    # (with the embodiment mapping it normalises by: bh07-train links the trainer library, whose
    # copy of it is hidden)
    add_library(bh07_data OBJECT src/train/data/mapping.cpp src/train/data/hdf5_file.cpp
      src/train/data/dataset.cpp src/train/data/loader.cpp src/model/embodiment.cpp)
    target_include_directories(bh07_data PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src
      ${CMAKE_CURRENT_SOURCE_DIR}/include PRIVATE ${HDF5_INCLUDE_DIRS})
    target_compile_definitions(bh07_data PRIVATE ${HDF5_DEFINITIONS})
    target_link_libraries(bh07_data PUBLIC ${HDF5_C_LIBRARIES} Threads::Threads)
    target_compile_options(bh07_data PRIVATE ${BH07_WARNINGS})
    target_link_libraries(bh07-train PRIVATE bh07_data)
    target_compile_definitions(bh07-train PRIVATE BH07_HAVE_HDF5)
  else()
    message(STATUS "bh07-train without HDF5 datasets (install libhdf5-dev for --data hdf5:FILE)")
  endif()
endif()

# ---------------------------------------------------------------------------------- tools
# JSON (config.json, safetensors headers, test manifests) through nlohmann/json: the tools' and
# tests' only parser, never linked into the runtime library.
if(BH07_BUILD_TOOLS OR BH07_BUILD_TESTS OR BH07_FUZZ)
  find_package(nlohmann_json 3.10 QUIET)
  if(NOT TARGET nlohmann_json::nlohmann_json)
    message(FATAL_ERROR "bh07's tools need nlohmann/json (Debian: apt-get install -y nlohmann-json3-dev)")
  endif()
  add_library(bh07_json STATIC src/tools/json.cpp)
  target_include_directories(bh07_json PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
    ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(bh07_json PRIVATE nlohmann_json::nlohmann_json)
  target_compile_options(bh07_json PRIVATE ${BH07_WARNINGS})
endif()
if(BH07_BUILD_TOOLS)
  add_executable(bh07-convert
    src/tools/convert_main.cpp
    src/tools/assemble.cpp
    src/tools/torch_checkpoint.cpp
    src/tools/safetensors.cpp src/tools/mapped_file.cpp
    src/tools/checkpoint.cpp
    src/tools/presets.cpp
    src/tools/tokenizer_json.cpp
    src/tools/official_prompt.cpp
    src/tools/embodiment_json.cpp)
  target_link_libraries(bh07-convert PRIVATE bh07_objects bh07_json)
  target_compile_options(bh07-convert PRIVATE ${BH07_WARNINGS})
  add_executable(bh07-eval-quant src/tools/eval_quant_main.cpp)
  target_link_libraries(bh07-eval-quant PRIVATE bh07_objects)
  target_compile_options(bh07-eval-quant PRIVATE ${BH07_WARNINGS})
  install(TARGETS bh07-convert bh07-eval-quant RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()

if(BH07_BUILD_EXAMPLES)
  add_subdirectory(examples/c)
endif()

if(BH07_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(BH07_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

# ---------------------------------------------------------------------------------- install
install(TARGETS bh07 bh07_static EXPORT bh07Targets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES include/bh07.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT bh07Targets NAMESPACE bh07:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bh07)
configure_package_config_file(cmake/bh07Config.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/bh07Config.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bh07)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/bh07ConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/bh07Config.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/bh07ConfigVersion.cmake
  cmake/FindCXSparse.cmake
  cmake/FindUtf8proc.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bh07)
configure_file(cmake/bh07.pc.in ${CMAKE_CURRENT_BINARY_DIR}/bh07.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/bh07.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
# The Python package (bindings/python/bh07), beside Debian's own: <prefix>/lib/python3/dist-packages
# is on python3's path for /usr/local. _install.py tells it where the library went.
set(BH07_PYTHON_INSTALL_DIR "lib/python3/dist-packages" CACHE STRING
  "Where cmake --install puts the bh07 Python package (relative to the prefix)")
install(DIRECTORY bindings/python/bh07 DESTINATION ${BH07_PYTHON_INSTALL_DIR}
  PATTERN "__pycache__" EXCLUDE PATTERN "_install.py" EXCLUDE)
install(CODE "
  set(dir \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/${BH07_PYTHON_INSTALL_DIR}/bh07\")
  file(WRITE \"\${dir}/_install.py\"
    \"# Written by cmake --install: where it put libbh07.\\nLIBDIR = \\\"\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_LIBDIR}\\\"\\n\")
  message(STATUS \"Installing: \${dir}/_install.py\")")
