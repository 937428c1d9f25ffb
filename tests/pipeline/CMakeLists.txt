tomosinter_add_test(NAME pipeline_base_test
  SRCS option_reader_test.cc csv_test.cc
  LINK tomosinter::pipeline_base)
tomosinter_add_test(NAME pipeline_cli_test
  SRCS cli_test.cc scene_test.cc
  LINK tomosinter::pipeline)
