# The tensor-core kernel tests built for another architecture (the portable path and AArch64's
# NEON kernels), run
# under qemu-user by tests/run_tests.sh:
#   cmake -S tests/cross -B build-aarch64 -DCMAKE_TOOLCHAIN_FILE=cmake/aarch64-linux-gnu.cmake
#   cmake --build build-aarch64 && qemu-aarch64 build-aarch64/bh07_kernel_tests
# Only the core layer (no CXSparse) and GoogleTest built from Debian's sources.
cmake_minimum_required(VERSION 3.25)
project(bh07_cross_kernels CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../..)
set(GTEST_SRC /usr/src/googletest/googletest CACHE PATH "GoogleTest sources")
find_path(EIGEN_INCLUDE Eigen/Core PATHS /usr/include/eigen3 NO_CMAKE_FIND_ROOT_PATH REQUIRED)

add_library(cross_gtest STATIC ${GTEST_SRC}/src/gtest-all.cc ${GTEST_SRC}/src/gtest_main.cc)
target_include_directories(cross_gtest PUBLIC ${GTEST_SRC}/include PRIVATE ${GTEST_SRC})
find_package(Threads REQUIRED)
target_link_libraries(cross_gtest PUBLIC Threads::Threads)

include(${ROOT}/cmake/kernel_sources.cmake)
list(TRANSFORM BH07_KERNEL_SOURCES PREPEND ${ROOT}/)
add_executable(bh07_kernel_tests ${ROOT}/tests/unit/kernels_test.cpp
  ${ROOT}/tests/unit/attention_kernels_test.cpp ${BH07_KERNEL_SOURCES})
target_include_directories(bh07_kernel_tests PRIVATE ${ROOT}/include ${ROOT}/src)
target_include_directories(bh07_kernel_tests SYSTEM PRIVATE ${EIGEN_INCLUDE})
target_compile_options(bh07_kernel_tests PRIVATE -Wall -Wextra -Werror)
target_link_libraries(bh07_kernel_tests PRIVATE cross_gtest)
bh07_kernel_flags(bh07_kernel_tests ${ROOT}/ OFF)
target_link_options(bh07_kernel_tests PRIVATE -static)
