add_executable(bh07_control_loop control_loop.c)
target_link_libraries(bh07_control_loop PRIVATE bh07)
target_compile_options(bh07_control_loop PRIVATE -Wall -Wextra -pedantic ${BH07_WARNINGS})
set_target_properties(bh07_control_loop PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
