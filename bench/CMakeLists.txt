find_package(benchmark REQUIRED)
# bench/bench_<name>.cpp -> one Google Benchmark executable each.
file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${bench_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE dama_core benchmark::benchmark)
  target_precompile_headers(${name} REUSE_FROM dama_pch)
endforeach()
