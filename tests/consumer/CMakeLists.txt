# A C-only downstream project: find_package(bh07) from an installed prefix, one program per
# target. No C++ is enabled here, so the static library must bring its own runtime.
cmake_minimum_required(VERSION 3.25)
project(bh07_consumer LANGUAGES C)
find_package(bh07 REQUIRED)
add_executable(consumer_shared consumer.c)
target_link_libraries(consumer_shared PRIVATE bh07::bh07)
add_executable(consumer_static consumer.c)
target_link_libraries(consumer_static PRIVATE bh07::bh07_static)
