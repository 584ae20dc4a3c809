// ldm-can-dbc: writes the DBC of the CAN protocol (node 1), generated from its table, to stdout
// or a file, or checks that a file holds exactly that text.
//
//   ldm-can-dbc                          the DBC on stdout
//   ldm-can-dbc --out docs/can/ldm.dbc   written to the file
//   ldm-can-dbc --check docs/can/ldm.dbc exit 0 when the file is up to date, else 1 with the
//                                        first difference on stderr
// Exit status: 0 done, 1 a file differs or cannot be read or written, 2 a usage error.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <fstream>
#include <iostream>
#include <iterator>
#include <optional>
#include <sstream>
#include <string>

#include "ldm/host/dbc.hpp"

namespace {

std::optional<std::string> read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream s;
  s << in.rdbuf();
  if (in.bad()) return std::nullopt;
  return s.str();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "Writes the DBC (Vector CANdb++ format) of the ldm CAN protocol for node 1, generated from the "
      "protocol's table (node n adds (n - 1) << 5 to each id), to stdout or --out FILE; --check FILE "
      "compares instead.",
      "ldm-can-dbc"};
  std::string out_path;
  std::string check_path;
  auto* out =
      app.add_option("--out", out_path, "Write the DBC to FILE (instead of stdout)")->type_name("FILE");
  app.add_option("--check", check_path,
                 "Exit 1, saying where, when FILE differs from the DBC this would write")
      ->type_name("FILE")
      ->excludes(out);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;  // --help: 0; a usage error: 2, with CLI11's message
  }

  try {
    const std::string dbc = ldm::host::make_dbc();
    if (!check_path.empty()) {
      const auto have = read_file(check_path);
      if (!have) {
        std::cerr << "ldm-can-dbc: cannot read " << check_path << "\n";
        return 1;
      }
      const std::string diff = ldm::host::describe_difference(dbc, *have);
      if (!diff.empty()) {
        std::cerr << "ldm-can-dbc: " << check_path << " differs from the DBC of the protocol table\n"
                  << diff << "run: ldm-can-dbc --out " << check_path << "\n";
        return 1;
      }
      std::cout << check_path << " is up to date\n";
      return 0;
    }
    if (!out_path.empty()) {
      std::ofstream f(out_path, std::ios::binary | std::ios::trunc);
      f << dbc;
      f.close();
      if (!f) {
        std::cerr << "ldm-can-dbc: cannot write " << out_path << "\n";
        return 1;
      }
      return 0;
    }
    std::cout << dbc;
    std::cout.flush();
    if (!std::cout || std::fflush(stdout) != 0) {
      std::cerr << "ldm-can-dbc: cannot write to stdout\n";
      return 1;
    }
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "ldm-can-dbc: " << e.what() << "\n";
    return 1;
  }
}
