// deploy/ cannot run here (no cluster, no Docker engine, no systemd in CI):
// parse every manifest and check the fields that matter.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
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

TEST(Deploy, DdsDefaultsArePinnedToLoopbackAndTheLanFileIsAnExample) {
  const std::string lo = slurp(kDeploy + "/dds/cyclonedds-loopback.xml");
  EXPECT_NE(lo.find("<NetworkInterface name=\"lo\"/>"), std::string::npos);
  EXPECT_NE(lo.find("<AllowMulticast>false</AllowMulticast>"), std::string::npos);
  const std::string lan = slurp(kDeploy + "/dds/cyclonedds-lan.example.xml");
  EXPECT_NE(lan.find("EXAMPLE ONLY, never a default"), std::string::npos);
}

}  // namespace
