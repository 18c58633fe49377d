// higher compare | plot: runs side by side, as a table and as curves (drawn by gnuplot).
#include <stdlib.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>

#include <nlohmann/json.hpp>

#include "agent/train.h"
#include "cli/command_line.h"
#include "cli/commands.h"
#include "base/file_util.h"

namespace higher {
namespace {

// A run's evaluations; throws when it has none (not a run directory, or none written yet).
std::vector<nlohmann::json> RunMetrics(const std::string& run) {
  if (!std::filesystem::exists(run + "/metrics.jsonl")) {
    throw std::runtime_error(run + ": no metrics.jsonl (is it a run directory?)");
  }
  std::vector<nlohmann::json> lines = ReadMetricsLines(run);
  if (lines.empty()) throw std::runtime_error(run + "/metrics.jsonl: no evaluations yet");
  return lines;
}

// A metric by dotted path ("success_heldout_by_kind.relation"); NaN when the line lacks it.
double Metric(const nlohmann::json& line, const std::string& path) {
  const nlohmann::json* node = &line;
  std::stringstream parts(path);
  for (std::string key; std::getline(parts, key, '.');) {
    if (!node->is_object() || !node->contains(key)) return std::nan("");
    node = &(*node)[key];
  }
  return node->is_number() ? node->get<double>() : std::nan("");
}

std::string Fixed(double value, int digits) {
  if (std::isnan(value)) return "-";
  char text[32];
  std::snprintf(text, sizeof(text), "%.*f", digits, value);
  return text;
}

}  // namespace

int RunCompareRuns(const CompareRunsOptions& options) {
  // One row a run: its last evaluation, and its best on the headline figure.
  nlohmann::json rows = nlohmann::json::array();
  for (const std::string& run : options.runs) {
    const std::vector<nlohmann::json> lines = RunMetrics(run);
    const nlohmann::json& last = lines.back();
    double best = std::nan("");
    int64_t best_steps = 0;
    for (const nlohmann::json& line : lines) {
      const double value = Metric(line, options.metric);
      if (!std::isnan(value) && (std::isnan(best) || value > best)) {
        best = value;
        best_steps = line.value("env_steps", int64_t{0});
      }
    }
    rows.push_back({{"run", run},
                    {"relabel", last.value("relabel", "")},
                    {"env_steps", last.value("env_steps", int64_t{0})},
                    {"wall_s", last.value("wall_s", 0.0)},
                    {"metric", options.metric},
                    {"final", Metric(last, options.metric)},
                    {"best", best},
                    {"best_env_steps", best_steps},
                    {"success_train", Metric(last, "success_train")},
                    {"success_heldout", Metric(last, "success_heldout")},
                    {"success_heldout_phrasings", Metric(last, "success_heldout_phrasings")}});
  }
  if (options.json) {
    std::cout << rows.dump(2) << "\n";
    return 0;
  }
  std::printf("%s: final (best at env steps)\n", options.metric.c_str());
  std::printf("%-28s %-8s %9s %8s %15s %8s %8s %9s\n", "run", "relabel", "env steps", "wall s", "final (best@)",
              "train", "held-out", "phrasings");
  for (const nlohmann::json& row : rows) {
    const std::string best = Fixed(row["final"], 3) + " (" + Fixed(row["best"], 2) + "@" +
                             std::to_string(row["best_env_steps"].get<int64_t>() / 1000) + "k)";
    std::printf("%-28s %-8s %9lld %8.0f %15s %8s %8s %9s\n", row["run"].get<std::string>().c_str(),
                row["relabel"].get<std::string>().c_str(), static_cast<long long>(row["env_steps"].get<int64_t>()),
                row["wall_s"].get<double>(), best.c_str(), Fixed(row["success_train"], 3).c_str(),
                Fixed(row["success_heldout"], 3).c_str(), Fixed(row["success_heldout_phrasings"], 3).c_str());
  }
  return 0;
}

namespace {

// Runs that differ only by seed: the same config.json and relabel source.
struct RunGroup {
  std::string label;
  std::vector<std::vector<nlohmann::json>> runs;
};

std::vector<RunGroup> GroupRuns(const std::vector<std::string>& runs) {
  std::vector<RunGroup> groups;
  std::map<std::string, size_t> index;
  for (const std::string& run : runs) {
    std::vector<nlohmann::json> lines = RunMetrics(run);
    std::string config;
    ReadFile(run + "/config.json", &config);
    const std::string relabel = lines.back().value("relabel", "");
    const std::string key = relabel + "\n" + config;
    if (index.count(key) == 0) {
      index[key] = groups.size();
      groups.push_back({relabel + ": " + std::filesystem::path(run).filename().string(), {}});
    }
    groups[index[key]].runs.push_back(std::move(lines));
  }
  for (RunGroup& group : groups) {
    if (group.runs.size() > 1) group.label += " (" + std::to_string(group.runs.size()) + " seeds: mean, min-max band)";
  }
  return groups;
}

// Gnuplot's single-quoted string: only the quote itself is doubled.
std::string GnuplotString(const std::string& text) {
  std::string out = "'";
  for (char c : text) out += c == '\'' ? std::string("''") : std::string(1, c);
  return out + "'";
}

}  // namespace

int RunPlot(const PlotOptions& options) {
  const std::vector<RunGroup> groups = GroupRuns(options.runs);

  // A scratch folder for the data and the script, removed whatever happens.
  char scratch_template[] = "/tmp/higher-plot-XXXXXX";
  if (mkdtemp(scratch_template) == nullptr) throw std::runtime_error("cannot create a scratch folder in /tmp");
  const std::filesystem::path scratch(scratch_template);
  struct Cleanup {
    std::filesystem::path path;
    ~Cleanup() {
      std::error_code ignored;
      std::filesystem::remove_all(path, ignored);
    }
  } cleanup{scratch};

  // Per group: env steps, mean, min, max over the runs that have the evaluation.
  std::string plot = "plot ";
  for (size_t g = 0; g < groups.size(); ++g) {
    std::map<int64_t, std::vector<double>> by_step;
    for (const auto& lines : groups[g].runs) {
      for (const nlohmann::json& line : lines) {
        const double value = Metric(line, options.metric);
        if (!std::isnan(value)) by_step[line.value("env_steps", int64_t{0})].push_back(value);
      }
    }
    if (by_step.empty()) throw std::runtime_error(groups[g].label + ": no \"" + options.metric + "\" in its metrics");
    std::ostringstream data;
    for (const auto& [steps, values] : by_step) {
      double sum = 0;
      for (double v : values) sum += v;
      data << steps << " " << sum / values.size() << " " << *std::min_element(values.begin(), values.end()) << " "
           << *std::max_element(values.begin(), values.end()) << "\n";
    }
    const std::string file = (scratch / ("group" + std::to_string(g) + ".dat")).string();
    WriteFileAtomically(file, data.str());
    const int colour = static_cast<int>(g) + 1;
    if (groups[g].runs.size() > 1) {
      plot += GnuplotString(file) + " using 1:3:4 with filledcurves fs transparent solid 0.2 noborder lc " +
              std::to_string(colour) + " notitle, ";
    }
    plot += GnuplotString(file) + " using 1:2 with linespoints lw 2 pt 7 ps 0.6 lc " + std::to_string(colour) +
            " title " + GnuplotString(groups[g].label) + (g + 1 < groups.size() ? ", " : "\n");
  }

  // The script, run by gnuplot into a temporary PNG that is renamed when complete.
  const std::string temporary = options.out + ".tmp.png";
  const std::string script = "set terminal pngcairo noenhanced size 960,600 font 'sans,11'\n"
                             "set output " + GnuplotString(temporary) + "\n"
                             "set title " + GnuplotString(options.title.empty() ? options.metric : options.title) + "\n"
                             "set xlabel 'environment steps'\nset ylabel " + GnuplotString(options.metric) + "\n"
                             "set yrange [0:1]\nset grid\nset key bottom right\nset format x '%.0s%c'\n" + plot;
  const std::string script_path = (scratch / "plot.gp").string();
  WriteFileAtomically(script_path, script);
  const std::string log_path = (scratch / "gnuplot.log").string();
  const int status = std::system(("gnuplot '" + script_path + "' > '" + log_path + "' 2>&1").c_str());
  if (status != 0) {
    std::string log;
    ReadFile(log_path, &log);
    std::error_code ignored;
    std::filesystem::remove(temporary, ignored);
    if (WIFEXITED(status) && WEXITSTATUS(status) == 127) {
      throw std::runtime_error("gnuplot is not installed (bash scripts/install-deps.sh installs gnuplot-nox)");
    }
    throw std::runtime_error("gnuplot failed: " + log.substr(0, log.find('\n')));
  }
  std::filesystem::rename(temporary, options.out);
  std::cout << "wrote " << options.out << " (" << groups.size() << (groups.size() == 1 ? " curve, " : " curves, ")
            << options.metric << ")\n";
  return 0;
}

void AddReportCommands(CLI::App* app, int* exit_code) {
  const auto compare_runs = std::make_shared<CompareRunsOptions>();
  CLI::App* compare_runs_command = app->add_subcommand("compare", "Runs side by side: final and best success, env steps, wall time");
  compare_runs_command->add_option("runs", compare_runs->runs, "Run directories")->required()->check(CLI::ExistingDirectory);
  compare_runs_command->add_option("--metric", compare_runs->metric, "The figure compared, a dotted path into metrics.jsonl");
  compare_runs_command->add_flag("--json", compare_runs->json, "Print JSON");
  compare_runs_command->callback([=] { *exit_code = RunCompareRuns(*compare_runs); });

  const auto plot_options = std::make_shared<PlotOptions>();
  CLI::App* plot_command = app->add_subcommand(
      "plot", "Success against env steps as a PNG (gnuplot): one curve per config, mean and min-max band over seeds");
  plot_command->add_option("runs", plot_options->runs, "Run directories")->required()->check(CLI::ExistingDirectory);
  plot_command->add_option("--out", plot_options->out, "The PNG written");
  plot_command->add_option("--metric", plot_options->metric, "The figure plotted, a dotted path into metrics.jsonl");
  plot_command->add_option("--title", plot_options->title, "Plot title (default: the metric)");
  plot_command->callback([=] { *exit_code = RunPlot(*plot_options); });
}

}  // namespace higher
