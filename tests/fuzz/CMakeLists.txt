# libFuzzer harnesses (clang only; configured with -DBH07_FUZZ=ON, which also instruments the
# library). tests/fuzz/run_fuzzers.sh builds them with ASan+UBSan, makes the seed corpora with
# the converter and runs each for a given time.
set(BH07_FUZZERS fuzz_gguf_buffer fuzz_gguf_file fuzz_safetensors fuzz_config_json fuzz_image
  fuzz_tokenizer fuzz_torch_checkpoint)
foreach(f ${BH07_FUZZERS})
  add_executable(${f} ${f}.cpp)
  target_link_libraries(${f} PRIVATE bh07_objects)
  target_link_options(${f} PRIVATE -fsanitize=fuzzer)
  target_compile_options(${f} PRIVATE ${BH07_WARNINGS})
endforeach()
target_sources(fuzz_safetensors PRIVATE ${PROJECT_SOURCE_DIR}/src/tools/safetensors.cpp ${PROJECT_SOURCE_DIR}/src/tools/mapped_file.cpp)
target_link_libraries(fuzz_safetensors PRIVATE bh07_json)
target_sources(fuzz_config_json PRIVATE ${PROJECT_SOURCE_DIR}/src/tools/checkpoint.cpp
  ${PROJECT_SOURCE_DIR}/src/tools/safetensors.cpp ${PROJECT_SOURCE_DIR}/src/tools/mapped_file.cpp)
target_link_libraries(fuzz_config_json PRIVATE bh07_json)
target_sources(fuzz_torch_checkpoint PRIVATE ${PROJECT_SOURCE_DIR}/src/tools/torch_checkpoint.cpp
  ${PROJECT_SOURCE_DIR}/src/tools/safetensors.cpp ${PROJECT_SOURCE_DIR}/src/tools/mapped_file.cpp)
target_link_libraries(fuzz_torch_checkpoint PRIVATE bh07_json)
target_sources(fuzz_tokenizer PRIVATE ${PROJECT_SOURCE_DIR}/src/tools/tokenizer_json.cpp)
target_link_libraries(fuzz_tokenizer PRIVATE bh07_json)
