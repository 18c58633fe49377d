# The `higher` executable: one file per command family, each registering its subcommands
# (command_line.h); main.cc parses and maps errors to exit codes.
add_executable(higher
  main.cc
  command_line.cc
  config_file.cc
  world_commands.cc
  bench_commands.cc
  bench_memory.cc
  data_commands.cc
  progress.cc
  train_commands.cc
  generator_commands.cc
  agent_commands.cc
  report_commands.cc
  workers.cc
)
pkg_check_modules(LIBEDIT REQUIRED IMPORTED_TARGET libedit)  # line editing in higher shell
target_link_libraries(higher PRIVATE envs tokenizer data agent_train instruction_gen CLI11::CLI11 PkgConfig::LIBEDIT)
