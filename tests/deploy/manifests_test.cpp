// deploy/ cannot run here (no cluster, no Docker engine, no systemd in CI):
// parse every manifest and check the fields that matter.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

namespace {

const std::string kDeploy = IMPACTSIM_DEPLOY_DIR;

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

YAML::Node k8s(const std::string& name) { return YAML::LoadFile(kDeploy + "/k8s/" + name); }

TEST(Deploy, EveryKubernetesManifestParsesAndIsNamed) {
  const YAML::Node kustomization = k8s("kustomization.yaml");
  ASSERT_TRUE(kustomization["resources"].IsSequence());
  EXPECT_GE(kustomization["resources"].size(), 6u);
  for (const auto& r : kustomization["resources"]) {
    const std::string file = r.as<std::string>();
    ASSERT_TRUE(std::filesystem::exists(kDeploy + "/k8s/" + file)) << file;
    const YAML::Node doc = k8s(file);
    EXPECT_TRUE(doc["apiVersion"].IsScalar()) << file;
    EXPECT_TRUE(doc["kind"].IsScalar()) << file;
    EXPECT_FALSE(doc["metadata"]["name"].as<std::string>("").empty()) << file;
  }
}

TEST(Deploy, DeploymentHasReplicasGrpcProbesAndResources) {
  const YAML::Node d = k8s("deployment.yaml");
  EXPECT_EQ(d["kind"].as<std::string>(), "Deployment");
  EXPECT_GE(d["spec"]["replicas"].as<int>(), 2);
  const YAML::Node c = d["spec"]["template"]["spec"]["containers"][0];
  for (const char* probe : {"readinessProbe", "livenessProbe"}) {
    std::string command;
    for (const auto& a : c[probe]["exec"]["command"]) command += a.as<std::string>() + " ";
    EXPECT_NE(command.find("impactctl --server localhost:50051 --tls-ca "), std::string::npos) << probe;
    EXPECT_NE(command.find(" health "), std::string::npos) << probe;
  }
  EXPECT_TRUE(c["resources"]["requests"]["cpu"].IsScalar());
  EXPECT_TRUE(c["resources"]["limits"]["memory"].IsScalar());
  bool listen = false, token = false, tls = false;
  for (const auto& a : c["args"]) {
    listen = listen || a.as<std::string>() == "--listen";
    token = token || a.as<std::string>() == "--token-file";
    tls = tls || a.as<std::string>() == "--tls-cert";
  }
  EXPECT_TRUE(listen) << "a non-loopback address only by explicit flag";
  EXPECT_TRUE(token && tls) << "off loopback only with a token and TLS";
  std::set<std::string> secrets;
  for (const auto& v : d["spec"]["template"]["spec"]["volumes"])
    if (v["secret"]) secrets.insert(v["secret"]["secretName"].as<std::string>());
  EXPECT_EQ(secrets, (std::set<std::string>{"impactsim-auth", "impactsim-tls"}));
  EXPECT_EQ(d["spec"]["template"]["spec"]["securityContext"]["runAsNonRoot"].as<bool>(), true);
  EXPECT_EQ(d["spec"]["selector"]["matchLabels"]["app"].as<std::string>(),
            d["spec"]["template"]["metadata"]["labels"]["app"].as<std::string>());
}

TEST(Deploy, TheReplicasShareOnePostgresWhoseUriAndPasswordComeFromASecret) {
  const YAML::Node d = k8s("deployment.yaml");
  const YAML::Node c = d["spec"]["template"]["spec"]["containers"][0];
  for (const auto& a : c["args"]) EXPECT_NE(a.as<std::string>(), "--store") << "the store comes from the Secret";
  std::map<std::string, std::string> from_secret;  // env name -> secret/key
  for (const auto& e : c["env"])
    if (e["valueFrom"] && e["valueFrom"]["secretKeyRef"])
      from_secret[e["name"].as<std::string>()] = e["valueFrom"]["secretKeyRef"]["name"].as<std::string>() + "/" +
                                                 e["valueFrom"]["secretKeyRef"]["key"].as<std::string>();
  EXPECT_EQ(from_secret["IMPACTSIM_STORE"], "impactsim-store/uri");
  EXPECT_EQ(from_secret["PGPASSWORD"], "impactsim-store/password");
  const YAML::Node pg = k8s("postgres-statefulset.yaml");
  EXPECT_EQ(pg["kind"].as<std::string>(), "StatefulSet");
  EXPECT_EQ(pg["spec"]["replicas"].as<int>(), 1);
  EXPECT_EQ(pg["spec"]["volumeClaimTemplates"][0]["spec"]["accessModes"][0].as<std::string>(), "ReadWriteOnce");
  const YAML::Node pc = pg["spec"]["template"]["spec"]["containers"][0];
  std::string password_from;
  for (const auto& e : pc["env"])
    if (e["name"].as<std::string>() == "POSTGRES_PASSWORD")
      password_from = e["valueFrom"]["secretKeyRef"]["name"].as<std::string>("");
  EXPECT_EQ(password_from, "impactsim-store") << "the same Secret, never a literal";
  const YAML::Node svc = k8s("postgres-service.yaml");
  EXPECT_EQ(svc["spec"]["ports"][0]["port"].as<int>(), 5432);
  EXPECT_EQ(svc["spec"]["selector"]["app"].as<std::string>(),
            pg["spec"]["template"]["metadata"]["labels"]["app"].as<std::string>());
}

TEST(Deploy, HeadlessServicePdbHpaAndDdsConfig) {
  const YAML::Node svc = k8s("service-headless.yaml");
  EXPECT_EQ(svc["spec"]["clusterIP"].as<std::string>(), "None");
  EXPECT_EQ(svc["spec"]["ports"][0]["port"].as<int>(), 50051);
  const YAML::Node pdb = k8s("pdb.yaml");
  EXPECT_EQ(pdb["kind"].as<std::string>(), "PodDisruptionBudget");
  EXPECT_TRUE(pdb["spec"]["minAvailable"].IsScalar());
  const YAML::Node hpa = k8s("hpa.yaml");
  EXPECT_EQ(hpa["spec"]["scaleTargetRef"]["name"].as<std::string>(), "impactsim-server");
  EXPECT_GT(hpa["spec"]["maxReplicas"].as<int>(), hpa["spec"]["minReplicas"].as<int>());
  const std::string dds = k8s("configmap-dds.yaml")["data"]["cyclonedds.xml"].as<std::string>();
  EXPECT_NE(dds.find("<AllowMulticast>false</AllowMulticast>"), std::string::npos);
  EXPECT_NE(dds.find("impactsim-server.impactsim.svc.cluster.local"), std::string::npos);
}

TEST(Deploy, CiWorkflowRunsTheSuiteAndKeepsTheArtifacts) {
  const YAML::Node w = YAML::LoadFile(kDeploy + "/ci/github-actions.yml");
  const YAML::Node steps = w["jobs"]["scenarios"]["steps"];
  ASSERT_TRUE(steps.IsSequence());
  bool suite = false, upload = false, build = false;
  for (const auto& s : steps) {
    const std::string run = s["run"].as<std::string>("");
    build = build || run.find("scripts/install-deps.sh") != std::string::npos;
    suite = suite || run.find("impactctl ci examples/ci-suite.yaml --junit report.xml") != std::string::npos;
    if (s["uses"].as<std::string>("").rfind("actions/upload-artifact", 0) == 0) {
      const std::string paths = s["with"]["path"].as<std::string>();
      upload = paths.find("report.xml") != std::string::npos && paths.find(".svg") != std::string::npos;
    }
  }
  EXPECT_TRUE(build);
  EXPECT_TRUE(suite);
  EXPECT_TRUE(upload);
  EXPECT_TRUE(std::filesystem::exists(kDeploy + "/../examples/ci-suite.yaml"));
}

TEST(Deploy, SystemdUnitIsHardenedAndLoopbackByDefault) {
  const std::string unit = slurp(kDeploy + "/systemd/impactsim-server.service");
  for (const char* line : {"DynamicUser=yes", "NoNewPrivileges=yes", "ProtectSystem=strict",
                           "StateDirectory=impactsim", "Environment=IMPACTSIM_LISTEN=127.0.0.1:50051",
                           "ExecStart=/usr/local/bin/impactsim-server", "[Install]"})
    EXPECT_NE(unit.find(line), std::string::npos) << line;
}

TEST(Deploy, DockerfileUsesTheProjectScriptsRunsAsNonRootAndChecksHealth) {
  const std::string df = slurp(kDeploy + "/container/Dockerfile");
  for (const char* text : {"FROM debian:12 AS build", "bash scripts/install-deps.sh", "scripts/build.sh",
                           "USER impactsim", "HEALTHCHECK", "\"health\"", "ENTRYPOINT [\"impactsim-server\"]"})
    EXPECT_NE(df.find(text), std::string::npos) << text;
  for (const char* text : {"IMPACTSIM_TOKEN_FILE=", "IMPACTSIM_TLS_CERT=", "IMPACTSIM_TLS_KEY=", "--tls-ca"})
    EXPECT_NE(df.find(text), std::string::npos) << "off loopback only with a token and TLS: " << text;
  EXPECT_GE(std::count(df.begin(), df.end(), '\n'), 10);
}

// What a command prints (empty if it cannot run).
std::string output_of(const std::string& command) {
  std::string out;
  if (std::FILE* p = popen(command.c_str(), "r")) {
    char buf[4096];
    std::size_t got;
    while ((got = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, got);
    pclose(p);
  }
  return out;
}

// The names of a dpkg Depends field ("a (>= 1), b | c" gives a, b, c).
std::set<std::string> depends_of(const std::string& package) {
  std::set<std::string> names;
  std::string field = output_of("dpkg-query -W -f='${Depends}' " + package + " 2>/dev/null");
  for (char& c : field)
    if (c == ',' || c == '|') c = ' ';
  std::istringstream words(field);
  std::string w;
  bool in_version = false;
  while (words >> w) {
    if (w.front() == '(') in_version = true;
    if (!in_version) names.insert(w.substr(0, w.find(':')));
    if (w.back() == ')') in_version = false;
  }
  return names;
}

// The container's runtime stage installs every library the two executables
// link directly (readelf's NEEDED, found by ldd, owned per dpkg): listed on
// its apt-get line, a dependency of a listed package, or in debian:12-slim.
// (jemalloc, linked without its runtime package there, made the image fail
// to start.)
TEST(Deploy, TheRuntimeStageHasEveryLibraryTheExecutablesLink) {
  if (output_of("command -v dpkg-query && command -v readelf && command -v ldd").empty())
    GTEST_SKIP() << "no dpkg-query, readelf or ldd";
  const std::string df = slurp(kDeploy + "/container/Dockerfile");
  const std::size_t runtime = df.find("FROM debian:12-slim");
  ASSERT_NE(runtime, std::string::npos);
  const std::size_t install = df.find("apt-get install", runtime);
  ASSERT_NE(install, std::string::npos);
  std::set<std::string> present = {"libc6", "libgcc-s1", "libstdc++6"};  // in debian:12-slim
  {
    std::string line = df.substr(install, df.find("&&", install) - install);
    for (char& c : line)
      if (c == '\\' || c == '\n') c = ' ';
    std::istringstream words(line);
    std::string w;
    std::set<std::string> listed;
    while (words >> w)
      if (w != "apt-get" && w != "install" && w.front() != '-') listed.insert(w);
    ASSERT_FALSE(listed.empty());
    for (const std::string& p : listed) {
      present.insert(p);
      for (const std::string& d : depends_of(p)) present.insert(d);
    }
  }
  for (const std::string binary : {IMPACTSIM_SERVER_PATH, IMPACTCTL_PATH}) {
    SCOPED_TRACE(binary);
    const std::string needed = output_of("readelf -d '" + binary + "'");
    const std::string resolved = output_of("ldd '" + binary + "'");
    if (needed.find("libasan") != std::string::npos || needed.find("libtsan") != std::string::npos ||
        needed.find("libubsan") != std::string::npos)
      GTEST_SKIP() << "a sanitizer build: the image's executables are built without one";
    std::istringstream lines(needed);
    std::string line;
    int libraries = 0;
    while (std::getline(lines, line)) {
      const std::size_t open = line.find("Shared library: [");
      if (open == std::string::npos) continue;
      const std::size_t name = open + 17;
      const std::string soname = line.substr(name, line.find(']', name) - name);
      // ldd: "<tab>libfoo.so.1 => /lib/x86_64-linux-gnu/libfoo.so.1 (0x...)"
      const std::size_t at = resolved.find(soname + " => ");
      ASSERT_NE(at, std::string::npos) << soname << " is not found by ldd";
      const std::size_t from = at + soname.size() + 4;
      const std::string path = resolved.substr(from, resolved.find(' ', from) - from);
      // dpkg has a library under /lib or under /usr/lib (Debian 12 merges them).
      const std::string other = path.rfind("/usr/", 0) == 0 ? path.substr(4) : "/usr" + path;
      std::string owner = output_of("dpkg-query -S '" + path + "' '" + other + "' 2>/dev/null");
      owner = owner.substr(0, owner.find_first_of(":\n"));
      ASSERT_FALSE(owner.empty()) << soname << " at " << path << " belongs to no package";
      EXPECT_TRUE(present.count(owner)) << soname << " (package " << owner
                                        << ") is not installed in the container's runtime stage";
      ++libraries;
    }
    EXPECT_GE(libraries, 5) << needed.substr(0, 300);
  }
}

TEST(Deploy, DdsDefaultsArePinnedToLoopbackAndTheLanFileIsAnExample) {
  const std::string lo = slurp(kDeploy + "/dds/cyclonedds-loopback.xml");
  EXPECT_NE(lo.find("<NetworkInterface name=\"lo\"/>"), std::string::npos);
  EXPECT_NE(lo.find("<AllowMulticast>false</AllowMulticast>"), std::string::npos);
  const std::string lan = slurp(kDeploy + "/dds/cyclonedds-lan.example.xml");
  EXPECT_NE(lan.find("EXAMPLE ONLY, never a default"), std::string::npos);
}

}  // namespace
