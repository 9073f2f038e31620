// stewart-care N M: solves the CARE with the controller's solver for an N-state, M-input system
// read from stdin (A, B, Q, R as row-major numbers) and prints P as JSON; exit 1 if unsolvable.
// Exists so that tests can check the solver against an independent one (scipy).
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "stewart/cli/cli.hpp"
#include "stewart/control/riccati.hpp"

namespace {

template <int N, int M>
int solve() {
  Eigen::Matrix<double, N, N> A, Q;
  Eigen::Matrix<double, N, M> B;
  Eigen::Matrix<double, M, M> R;
  auto read = [](auto& m) {
    for (int i = 0; i < m.rows(); ++i)
      for (int j = 0; j < m.cols(); ++j)
        if (!(std::cin >> m(i, j))) return false;
    return true;
  };
  if (!read(A) || !read(B) || !read(Q) || !read(R)) {
    std::fprintf(stderr, "stewart-care: error: expected %d numbers on stdin (A, B, Q, R)\n",
                 N * N + N * M + N * N + M * M);
    return 2;
  }
  const auto P = stewart::control::solveCare<N, M>(A, B, Q, R);
  if (!P) {
    std::cout << nlohmann::ordered_json{{"solved", false}}.dump() << '\n';
    return 1;
  }
  std::vector<std::vector<double>> rows(N, std::vector<double>(N));
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j)
      rows[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)] = (*P)(i, j);
  std::cout << nlohmann::ordered_json{{"solved", true}, {"P", rows}}.dump() << '\n';
  return 0;
}

}  // namespace

namespace {

int mainBody(int argc, char** argv) {
  CLI::App app{
      "Solves the CARE with the controller's solver for an N-state, M-input system read "
      "from stdin (A, B, Q, R row-major) and prints P as JSON; exit 1 if unsolvable.",
      "stewart-care"};
  stewart::cli::conventions(app, "printf '0 1 0 0  0 1  1 0 0 1  1' | stewart-care 2 1");
  std::string n, m;
  app.add_option("N", n, "states (2, 3, 4 or 6)")->required();
  app.add_option("M", m, "inputs (1, 1, 2 or 3)")->required();
  stewart::cli::parse(app, argc, argv);
  if (n == "2" && m == "1") return solve<2, 1>();
  if (n == "3" && m == "1") return solve<3, 1>();
  if (n == "4" && m == "2") return solve<4, 2>();
  if (n == "6" && m == "3") return solve<6, 3>();
  stewart::cli::fail("stewart-care", "sizes N M must be one of 2 1, 3 1, 4 2, 6 3");
}

}  // namespace

int main(int argc, char** argv) {
  return stewart::cli::guarded<>("stewart-care", [&] { return mainBody(argc, argv); });
}
