// higher compare | plot | report: runs side by side as a table, as curves (drawn by gnuplot), and as one HTML page.
#include <stdlib.h>

#include <algorithm>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "agent/train.h"
#include "cli/command_line.h"
#include "cli/commands.h"
#include "base/file_util.h"
#include "base/stats.h"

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

// The folder all the runs lie below (bench compare's OUT for OUT/oracle/seed0 and
// OUT/higher-scratch/seed0; a lone run's parent), or "" when they share none.
std::filesystem::path SharedFolder(const std::vector<std::string>& runs) {
  std::filesystem::path shared = std::filesystem::path(runs.front()).lexically_normal().parent_path();
  for (const std::string& other : runs) {
    const std::filesystem::path path = std::filesystem::path(other).lexically_normal();
    while (!shared.empty() && path.lexically_relative(shared).string().rfind("..", 0) == 0) shared = shared.parent_path();
  }
  return shared;
}

// A run's name on a plot: its path below the shared folder (oracle/seed0), or its folder's name
// where that path is empty.
std::string RunName(const std::string& run, const std::filesystem::path& shared) {
  const std::filesystem::path path = std::filesystem::path(run).lexically_normal();
  const std::string name = shared.empty() ? path.string() : path.lexically_relative(shared).string();
  return name.empty() || name == "." ? path.filename().string() : name;
}

std::vector<RunGroup> GroupRuns(const std::vector<std::string>& runs) {
  std::vector<RunGroup> groups;
  std::map<std::string, size_t> index;
  const std::filesystem::path shared = SharedFolder(runs);
  for (const std::string& run : runs) {
    std::vector<nlohmann::json> lines = RunMetrics(run);
    std::string config;
    ReadFile(run + "/config.json", &config);
    const std::string relabel = lines.back().value("relabel", "");
    const std::string key = relabel + "\n" + config;
    if (index.count(key) == 0) {
      index[key] = groups.size();
      groups.push_back({relabel + ": " + RunName(run, shared), {}});
    }
    groups[index[key]].runs.push_back(std::move(lines));
  }
  for (RunGroup& group : groups) {
    if (group.runs.size() > 1) group.label += " (" + std::to_string(group.runs.size()) + " seeds, mean)";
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

namespace {

// One curve: a group of runs and the metric's path in their lines.
struct Curve {
  const RunGroup* group;
  std::string path, label;
};

// The group's curves of one metric: itself, or with by_kind METRIC_by_kind.KIND for each kind
// any of its lines has. Labels name the group when there are several, and the metric when
// several are drawn.
void AddCurves(const std::vector<RunGroup>& groups, const RunGroup& group, const std::string& metric, bool name_metric,
               bool by_kind, std::vector<Curve>* curves) {
  // The label: what tells this curve from the others (the group alone when nothing else does).
  auto label = [&](const std::string& kind) {
    std::string text = groups.size() > 1 ? group.label : "";
    for (const std::string& part : {name_metric ? metric : std::string(), kind}) {
      if (!part.empty()) text += (text.empty() ? "" : text.back() == ':' ? " " : ": ") + part;
    }
    return text.empty() ? group.label : text;
  };
  if (!by_kind) {
    curves->push_back({&group, metric, label("")});
    return;
  }
  std::set<std::string> kinds;
  for (const auto& lines : group.runs) {
    for (const nlohmann::json& line : lines) {
      const auto found = line.find(metric + "_by_kind");
      if (found == line.end() || !found->is_object()) continue;
      for (const auto& item : found->items()) kinds.insert(item.key());
    }
  }
  if (kinds.empty()) throw std::runtime_error(group.label + ": no \"" + metric + "_by_kind\" in its metrics (--by-kind)");
  for (const std::string& kind : kinds) curves->push_back({&group, metric + "_by_kind." + kind, label(kind)});
}

// The curves: each metric (comma-separated) for each group.
std::vector<Curve> PlotCurves(const std::vector<RunGroup>& groups, const std::string& metrics, bool by_kind) {
  std::vector<std::string> names;
  std::stringstream list(metrics);
  for (std::string name; std::getline(list, name, ',');) {
    // With --by-kind, one kind's path stands for its metric: the default
    // "success_heldout_by_kind.relation" plots success_heldout for every kind (#37: it asked for
    // "success_heldout_by_kind.relation_by_kind").
    const size_t kind_part = name.find("_by_kind.");
    if (by_kind && kind_part != std::string::npos) name.erase(kind_part);
    names.push_back(name);
  }
  std::vector<Curve> curves;
  for (const RunGroup& group : groups) {
    for (const std::string& metric : names) AddCurves(groups, group, metric, names.size() > 1, by_kind, &curves);
  }
  return curves;
}

// Where the trials behind a rate are recorded: the episodes of a success figure
// (success_heldout_by_kind.relation: episodes_heldout_by_kind.relation), the labels of the
// generator's precision; "" for figures that are not rates.
std::string TrialsPath(const std::string& path) {
  const std::string success = "success_", precision = "generator_precision";
  if (path.compare(0, success.size(), success) == 0) return "episodes_" + path.substr(success.size());
  if (path.compare(0, precision.size(), precision) == 0) return "generator_labels" + path.substr(precision.size());
  return "";
}

// The Wilson 95% interval of a rate measured on `trials` trials; false where there is none to
// give (no trials recorded, or not a rate in [0, 1]).
bool RateInterval(double rate, double trials, Interval* interval) {
  if (!(trials >= 1) || !(rate >= 0 && rate <= 1)) return false;
  *interval = Wilson95(static_cast<int>(std::lround(rate * trials)), static_cast<int>(trials));
  return true;
}

// One point of a curve: the mean over the runs evaluated at these env steps, and its 95%
// interval, by how it was measured.
struct CurvePoint {
  int64_t env_steps = 0;
  double mean = 0, low = 0, high = 0;
  int runs = 0;
  std::string band;  // "seeds": Student's t over the runs; "episodes": Wilson over one run's trials; "none"
};

std::vector<CurvePoint> CurvePoints(const Curve& curve, bool shares) {
  // Each run's value (and its trials, where recorded) by env steps.
  std::map<int64_t, std::vector<std::pair<double, double>>> by_step;
  const std::string trials_path = TrialsPath(curve.path);
  for (const auto& lines : curve.group->runs) {
    for (const nlohmann::json& line : lines) {
      const double value = Metric(line, curve.path);
      const double trials = trials_path.empty() ? std::nan("") : Metric(line, trials_path);
      if (!std::isnan(value)) by_step[line.value("env_steps", int64_t{0})].push_back({value, trials});
    }
  }
  std::vector<CurvePoint> points;
  for (const auto& [steps, values] : by_step) {
    CurvePoint point{steps, 0, 0, 0, static_cast<int>(values.size()), "none"};
    std::vector<double> means;
    for (const auto& value : values) means.push_back(value.first);
    const MeanInterval interval = MeanInterval95(means);
    point.mean = point.low = point.high = interval.mean;
    if (values.size() > 1) {
      // Over seeds: the spread between runs, which holds the episodes' own noise too.
      point.band = "seeds";
      point.low = interval.mean - interval.half_width;
      point.high = interval.mean + interval.half_width;
      if (shares) {
        point.low = std::max(0.0, point.low);
        point.high = std::min(1.0, point.high);
      }
    } else if (Interval wilson; RateInterval(values[0].first, values[0].second, &wilson)) {
      // One run: its rate out of the episodes (or labels) it was measured on.
      point.band = "episodes";
      point.low = wilson.low;
      point.high = wilson.high;
    }
    points.push_back(point);
  }
  if (points.empty()) throw std::runtime_error(curve.group->label + ": no \"" + curve.path + "\" in its metrics");
  return points;
}

// Success, precision and shares keep the axis at [0, 1]; other figures get gnuplot's range.
bool PlotsShares(const std::string& metric, const std::vector<Curve>& curves) {
  bool shares = metric.find("success") != std::string::npos || metric.find("precision") != std::string::npos ||
                metric.find("share") != std::string::npos;
  for (const Curve& curve : curves) {
    for (const auto& lines : curve.group->runs) {
      for (const nlohmann::json& line : lines) {
        const double value = Metric(line, curve.path);
        shares = shares && (std::isnan(value) || (value >= 0 && value <= 1));
      }
    }
  }
  return shares;
}

nlohmann::json CurvePointsJson(const std::vector<Curve>& curves, const std::vector<std::vector<CurvePoint>>& points) {
  nlohmann::json out = nlohmann::json::array();
  for (size_t c = 0; c < curves.size(); ++c) {
    nlohmann::json rows = nlohmann::json::array();
    for (const CurvePoint& p : points[c]) {
      rows.push_back({{"env_steps", p.env_steps}, {"mean", p.mean}, {"ci95", {p.low, p.high}}, {"runs", p.runs}, {"band", p.band}});
    }
    out.push_back({{"label", curves[c].label}, {"metric", curves[c].path}, {"points", rows}});
  }
  return out;
}

// A scratch folder in /tmp, removed whatever happens.
struct ScratchFolder {
  std::filesystem::path path;
  ScratchFolder() {
    char scratch_template[] = "/tmp/higher-plot-XXXXXX";
    if (mkdtemp(scratch_template) == nullptr) throw std::runtime_error("cannot create a scratch folder in /tmp");
    path = scratch_template;
  }
  ~ScratchFolder() {
    std::error_code ignored;
    std::filesystem::remove_all(path, ignored);
  }
};

// gnuplot's plot command: per curve a data file in `scratch` (env steps, mean, low, high) and its
// band where it has one; *any_band says whether one has.
std::string PlotCommand(const std::vector<Curve>& curves, const std::vector<std::vector<CurvePoint>>& points,
                        const std::filesystem::path& scratch, bool* any_band) {
  std::string plot = "plot ";
  *any_band = false;
  for (size_t g = 0; g < curves.size(); ++g) {
    std::ostringstream data;
    bool band = false;
    for (const CurvePoint& p : points[g]) {
      data << p.env_steps << " " << p.mean << " " << p.low << " " << p.high << "\n";
      band = band || p.high > p.low;
    }
    const std::string file = (scratch / ("group" + std::to_string(g) + ".dat")).string();
    WriteFileAtomically(file, data.str());
    const int colour = static_cast<int>(g) + 1;
    if (band) {
      plot += GnuplotString(file) + " using 1:3:4 with filledcurves fs transparent solid 0.2 noborder lc " +
              std::to_string(colour) + " notitle, ";
    }
    *any_band = *any_band || band;
    plot += GnuplotString(file) + " using 1:2 with linespoints lw 2 pt 7 ps 0.6 lc " + std::to_string(colour) +
            " title " + GnuplotString(curves[g].label) + (g + 1 < curves.size() ? ", " : "\n");
  }
  return plot;
}

// Runs gnuplot on `script_path`, its output in `log_path`; a failure is an error that says why.
void RunGnuplot(const std::string& script_path, const std::string& log_path, const std::string& out) {
  const int status = std::system(("gnuplot '" + script_path + "' > '" + log_path + "' 2>&1").c_str());
  if (status == 0) return;
  // std::system ignores SIGINT in this process while gnuplot runs: a Ctrl-C that stopped
  // gnuplot stops the command too (#37: it was ignored).
  if (WIFSIGNALED(status) && (WTERMSIG(status) == SIGINT || WTERMSIG(status) == SIGTERM)) {
    throw std::runtime_error("interrupted while gnuplot drew " + out + "; nothing was written");
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 127) {
    throw std::runtime_error("gnuplot is not installed (bash scripts/install-deps.sh installs gnuplot-nox)");
  }
  // gnuplot's first line that says something, or how it ended (#37: an empty reason).
  std::string log, reason;
  ReadFile(log_path, &log);
  std::istringstream lines(log);
  for (std::string line; reason.empty() && std::getline(lines, line);) {
    if (line.find_first_not_of(" \t^") != std::string::npos) reason = line;
  }
  if (reason.empty()) {
    reason = WIFEXITED(status) ? "exit status " + std::to_string(WEXITSTATUS(status))
                               : "signal " + std::to_string(WTERMSIG(status));
  }
  throw std::runtime_error("gnuplot failed: " + reason);
}

}  // namespace

int RunPlot(const PlotOptions& options) {
  // The curves and their points.
  const std::vector<RunGroup> groups = GroupRuns(options.runs);
  const std::vector<Curve> curves = PlotCurves(groups, options.metric, options.by_kind);
  const bool shares = PlotsShares(options.metric, curves);
  std::vector<std::vector<CurvePoint>> points;
  for (const Curve& curve : curves) points.push_back(CurvePoints(curve, shares));

  // --json: the points, and nothing drawn.
  if (options.json) {
    std::cout << CurvePointsJson(curves, points).dump(2) << "\n";
    return 0;
  }

  // The data files and the plot command, in a scratch folder.
  const ScratchFolder scratch;
  bool any_band = false;
  const std::string plot = PlotCommand(curves, points, scratch.path, &any_band);
  int64_t last_steps = 0;
  for (const auto& curve : points) last_steps = std::max(last_steps, curve.back().env_steps);
  // Env steps as 20k, 300k; below 10k as they are, where "2.5k" would print as "2k".
  const std::string steps_format = last_steps < 10000 ? "%g" : "%.0s%c";
  // The title, and under it (gnuplot's "\n" joining two quoted strings) what the bands are.
  std::string title = GnuplotString(options.title.empty() ? options.metric + (options.by_kind ? " by kind" : "") : options.title);
  if (any_band) title += ".\"\\n\"." + GnuplotString("bands: 95% intervals (Student's t over seeds; one run's from its episodes, Wilson)");

  // The script, run by gnuplot into the scratch folder; the PNG is then written to --out atomically,
  // so that nothing beside --out is touched (a link there is replaced, never followed).
  const std::string temporary = (scratch.path / "plot.png").string();
  const std::string script = "set terminal pngcairo noenhanced size 960,600 font 'sans,11'\n"
                             "set output " + GnuplotString(temporary) + "\n"
                             "set title " + title + "\n"
                             "set xlabel 'environment steps'\nset ylabel " + GnuplotString(options.metric) + "\n" +
                             (shares ? "set yrange [0:1]\n" : "") + "set grid\n" + (curves.size() > 4 ? "set key outside below\n" : "set key bottom right\n") + "set format x '" + steps_format + "'\n" + plot;
  const std::string script_path = (scratch.path / "plot.gp").string();
  WriteFileAtomically(script_path, script);
  const std::string log_path = (scratch.path / "gnuplot.log").string();
  RunGnuplot(script_path, log_path, options.out);
  std::string png;
  if (!ReadFile(temporary, &png)) throw std::runtime_error("gnuplot wrote no image (" + log_path + ")");
  WriteFileAtomically(options.out, png);
  *options.messages << "wrote " << options.out << " (" << curves.size() << (curves.size() == 1 ? " curve, " : " curves, ")
            << options.metric << (options.by_kind ? " by kind" : "") << ")\n";
  return 0;
}

namespace {

// Text from a run, safe inside HTML.
std::string Html(const std::string& text) {
  std::string out;
  for (const char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

// A share as a percentage, or "-" when absent.
std::string Percent(const nlohmann::json& value) {
  return value.is_number() ? Fixed(100 * value.get<double>(), 1) + "%" : "-";
}

// A rate of a metrics line as a table cell: the percentage and, where the line records the
// episodes behind it, its Wilson 95% interval and those episodes.
std::string RateCell(const nlohmann::json& line, const std::string& path) {
  const double rate = Metric(line, path), trials = Metric(line, TrialsPath(path));
  if (std::isnan(rate)) return "<td>-</td>";
  std::string cell = "<td>" + Fixed(100 * rate, 1) + "%";
  if (Interval interval; RateInterval(rate, trials, &interval)) {
    cell += " <small>[" + Fixed(100 * interval.low, 1) + ", " + Fixed(100 * interval.high, 1) + "] of " + Fixed(trials, 0) + "</small>";
  }
  return cell + "</td>";
}

// The last evaluation of one run: each split's success overall and per goal kind.
std::string LastEvaluationTable(const std::string& run, const nlohmann::json& last) {
  std::string html = "<h3>" + Html(run) + " at " + std::to_string(last.value("env_steps", int64_t{0})) +
                     " env steps</h3>\n<table><tr><th>split</th><th>all</th><th>relation</th><th>region</th><th>near</th></tr>\n";
  for (const auto& [name, key] : std::vector<std::pair<std::string, std::string>>{
           {"training goals", "success_train"}, {"held-out goals", "success_heldout"}, {"held-out phrasings", "success_heldout_phrasings"}}) {
    html += "<tr><td>" + name + "</td>" + RateCell(last, key);
    for (const char* kind : {"relation", "region", "near"}) html += RateCell(last, key + "_by_kind." + kind);
    html += "</tr>\n";
  }
  return html + "</table>\n<p><small>Success, with its 95% interval (Wilson) and the episodes it was measured on where the run recorded them.</small></p>\n";
}

// The page, its parts in {{name}} slots that FillTemplate fills with HTML already escaped.
constexpr const char* kPageTemplate = R"(<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>higher report: {{first_run}}</title>
<style>
body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}
figure{display:inline-block;width:48%;margin:0 1% 1em 0;vertical-align:top}
img{width:100%}
figcaption{font-size:13px}
table{border-collapse:collapse;margin:1em 0}
td,th{border:1px solid #bbb;padding:3px 10px;text-align:left}
pre{background:#f4f4f4;padding:1em;overflow:auto;font-size:12px}
</style></head>
<body>
<h1>higher report</h1>
<h2>Runs</h2>
{{runs}}<h2>Curves</h2>
{{curves}}<h2>Last evaluation</h2>
{{evaluations}}<h2>Episodes ({{first_run}}, held-out goals)</h2>
{{episodes}}<h2>Commands</h2>
{{commands}}<h2>Config ({{first_run}}/config.json)</h2>
<pre>{{config}}</pre>
</body></html>
)";

// The template with each {{name}} replaced by its part; a slot without a part is a bug here.
std::string FillTemplate(const std::string& page, const std::map<std::string, std::string>& parts) {
  std::string out;
  size_t at = 0;
  for (size_t open = page.find("{{"); open != std::string::npos; open = page.find("{{", at)) {
    const size_t close = page.find("}}", open);
    if (close == std::string::npos) throw std::logic_error("report template: an unclosed slot at " + std::to_string(open));
    const auto part = parts.find(page.substr(open + 2, close - open - 2));
    if (part == parts.end()) throw std::logic_error("report template: no part for the slot at " + std::to_string(open));
    out += page.substr(at, open - at) + part->second;
    at = close + 2;
  }
  return out + page.substr(at);
}

// The curves, each a PNG beside the page, as the page's figures; figures a run lacks (the
// generator's, for a run without --relabel higher) are left out.
std::string CurveFigures(const ReportOptions& options) {
  struct Figure {
    std::string file, metric, title;
    bool by_kind;
  };
  const std::vector<Figure> figures = {
      {"splits.png", "success_train,success_heldout,success_heldout_phrasings", "success per split", false},
      {"kinds.png", "success_heldout", "held-out success per goal kind", true},
      {"precision.png", "generator_precision", "the generator's labels: oracle-judged precision per kind", true},
      {"labels.png", "generator_labels", "the generator's labels per kind, since the evaluation before", true},
      {"loss.png", "loss", "loss (mean over the updates since the evaluation before)", false},
      {"q.png", "mean_q", "mean Q", false},
      {"time.png", "time_s.collect,time_s.learn,time_s.evaluate,time_s.checkpoint", "seconds in each part, so far", false}};
  std::string images;
  for (const Figure& figure : figures) {
    PlotOptions plot;
    plot.runs = options.runs;
    plot.out = (std::filesystem::path(options.out) / figure.file).string();
    plot.metric = figure.metric;
    plot.title = figure.title;
    plot.by_kind = figure.by_kind;
    plot.messages = options.messages;
    try {
      RunPlot(plot);
    } catch (const std::runtime_error& e) {
      if (std::string(e.what()).find("in its metrics") == std::string::npos) throw;
      continue;
    }
    images += "<figure><img src=\"" + figure.file + "\" alt=\"" + Html(figure.title) + "\"><figcaption>" + Html(figure.title) +
              "</figcaption></figure>\n";
  }
  return images;
}

// A few episodes of the first run's agent, successes and failures, with their instructions.
// A run without an agent (metrics copied on their own, or a damaged checkpoint) still gets its
// page, which says why it has no episodes.
std::string EpisodeFigures(const ReportOptions& options) {
  std::string episodes;
  try {
    for (const FilmedEpisode& episode : FilmSampleEpisodes(options.runs.front(), options.out, 2, 2)) {
      const std::string caption = std::string(episode.success ? "success" : "failure") + ": " + episode.instruction;
      episodes += "<figure><img src=\"" + episode.file + "\" alt=\"" + Html(caption) + "\"><figcaption>" + Html(caption) +
                  "</figcaption></figure>\n";
    }
  } catch (const std::runtime_error& e) {
    std::cerr << "report: no episodes filmed: " << e.what() << "\n";
    return "<p>none filmed: " + Html(e.what()) + "</p>\n";
  }
  return episodes.empty() ? "<p>none</p>\n" : episodes;
}

// The runs, a row each.
std::string RunsTable(const std::vector<std::string>& runs) {
  std::string table = "<table><tr><th>run</th><th>relabel</th><th>env steps</th><th>wall time</th><th>held-out success</th></tr>\n";
  for (const std::string& run : runs) {
    const nlohmann::json last = RunMetrics(run).back();
    table += "<tr><td>" + Html(run) + "</td><td>" + Html(last.value("relabel", "")) + "</td><td>" +
             std::to_string(last.value("env_steps", int64_t{0})) + "</td><td>" + Fixed(last.value("wall_s", 0.0), 0) +
             " s</td><td>" + Percent(last.value("success_heldout", nlohmann::json())) + "</td></tr>\n";
  }
  return table + "</table>\n";
}

// Each run's commands: how it was started and resumed (commands.txt, which train writes).
std::string CommandsSection(const std::vector<std::string>& runs) {
  std::string commands;
  for (const std::string& run : runs) {
    std::string text;
    const bool recorded = ReadFile(run + "/commands.txt", &text);
    commands += "<h3>" + Html(run) + "</h3>\n" +
                (recorded ? "<pre>" + Html(text) + "</pre>\n" : std::string("<p>not recorded (commands.txt is missing)</p>\n"));
  }
  return commands;
}

}  // namespace

int RunReport(const ReportOptions& options) {
  std::error_code made;
  std::filesystem::create_directories(options.out, made);
  if (made) throw std::runtime_error("--out " + options.out + ": cannot create the folder (" + made.message() + ")");

  // The page's parts: the runs, the curves, the last evaluations, a few episodes, the commands and
  // the first run's config.
  const std::string images = CurveFigures(options);
  const std::string episodes = EpisodeFigures(options);
  std::string evaluations;
  for (const std::string& run : options.runs) evaluations += LastEvaluationTable(run, RunMetrics(run).back());
  std::string config;
  ReadFile(options.runs.front() + "/config.json", &config);

  // The page, written atomically.
  const std::string page = FillTemplate(kPageTemplate, {{"first_run", Html(options.runs.front())},
                                                        {"runs", RunsTable(options.runs)},
                                                        {"curves", images},
                                                        {"evaluations", evaluations},
                                                        {"episodes", episodes},
                                                        {"commands", CommandsSection(options.runs)},
                                                        {"config", Html(config)}});
  const std::string path = (std::filesystem::path(options.out) / "index.html").string();
  WriteFileAtomically(path, page);
  *options.messages << "wrote " << path << "\n";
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
      "plot", "Success against env steps as a PNG (gnuplot): one curve per config, the mean over seeds and its 95% interval");
  plot_command->add_option("runs", plot_options->runs, "Run directories")->required()->check(CLI::ExistingDirectory);
  plot_command->add_option("--out", plot_options->out, "The PNG written");
  plot_command->add_option("--metric", plot_options->metric, "The figure plotted, a dotted path into metrics.jsonl");
  plot_command->add_option("--title", plot_options->title, "Plot title (default: the metric)");
  const auto report_options = std::make_shared<ReportOptions>();
  CLI::App* report_command = app->add_subcommand("report", "One HTML page of runs: their curves, last evaluation and config");
  report_command->add_option("runs", report_options->runs, "Run directories")->required()->check(CLI::ExistingDirectory);
  report_command->add_option("--out", report_options->out, "The page's folder (index.html and its images)")->required();
  report_command->callback([=] { *exit_code = RunReport(*report_options); });
  plot_command->add_flag("--json", plot_options->json, "Print each curve's points and their 95% intervals as JSON; draw nothing");
  plot_command->add_flag("--by-kind", plot_options->by_kind,
                         "One curve per goal kind: METRIC_by_kind.KIND (e.g. --metric generator_precision --by-kind)");
  plot_command->callback([=] { *exit_code = RunPlot(*plot_options); });
}

}  // namespace higher
