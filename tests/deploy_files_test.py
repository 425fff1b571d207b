#!/usr/bin/python3
"""Checks the deployment files that no engine here can run: docker/k8s/rsp.yaml (no cluster),
docker/compose.yaml (no compose), and the Dockerfile's list of binaries, against each other and
against the gateway config generator. Debian's python3-yaml; run by ctest."""
import pathlib
import re
import subprocess
import unittest

import yaml

ROOT = pathlib.Path(__file__).resolve().parent.parent
DOCKER = ROOT / "docker"


def render_gateway(listen, backends, tls=None):
    flags = ["--tls", tls] if tls else []
    return subprocess.run([str(DOCKER / "gateway" / "render-config.sh"), *flags, listen,
                           *backends], check=True, capture_output=True, text=True).stdout


def dockerfile_stages():
    """Stage name -> its lines, from docker/Dockerfile."""
    stages, current = {}, None
    for line in (DOCKER / "Dockerfile").read_text().splitlines():
        match = re.match(r"FROM \S+ AS (\S+)", line)
        if match:
            current = stages.setdefault(match.group(1), [])
        elif current is not None:
            current.append(line)
    return stages


class KubernetesManifestTest(unittest.TestCase):
    def setUp(self):
        docs = list(yaml.safe_load_all((DOCKER / "k8s" / "rsp.yaml").read_text()))
        self.by_kind = {}
        for doc in docs:
            for field in ("apiVersion", "kind", "metadata", "spec" if doc["kind"] != "ConfigMap"
                          else "data"):
                self.assertIn(field, doc, doc.get("kind"))
            self.by_kind.setdefault(doc["kind"], []).append(doc)
        self.servers = self.by_kind["StatefulSet"][0]
        self.gateway = self.by_kind["Deployment"][0]

    def service(self, name):
        return next(s for s in self.by_kind["Service"] if s["metadata"]["name"] == name)

    def test_every_workload_selects_its_own_pods(self):
        for workload in (self.servers, self.gateway):
            labels = workload["spec"]["template"]["metadata"]["labels"]
            for key, value in workload["spec"]["selector"]["matchLabels"].items():
                self.assertEqual(labels.get(key), value, workload["metadata"]["name"])

    def test_servers_sit_behind_a_headless_service_that_finds_them(self):
        service = self.service(self.servers["spec"]["serviceName"])
        self.assertEqual(service["spec"]["clusterIP"], "None")
        labels = self.servers["spec"]["template"]["metadata"]["labels"]
        for key, value in service["spec"]["selector"].items():
            self.assertEqual(labels.get(key), value)

    def test_service_ports_name_container_ports(self):
        for workload, service in ((self.servers, "rsp-server"), (self.gateway, "rsp-gateway")):
            container = workload["spec"]["template"]["spec"]["containers"][0]
            names = {port["name"] for port in container["ports"]}
            for port in self.service(service)["spec"]["ports"]:
                self.assertIn(port["targetPort"], names, service)

    def test_servers_are_probed_with_the_standard_grpc_health_check_over_tls(self):
        container = self.servers["spec"]["template"]["spec"]["containers"][0]
        port = container["ports"][0]["containerPort"]
        args = container["args"]
        self.assertIn(f"0.0.0.0:{port}", args)
        ca = args[args.index("--tls-client-ca") + 1]
        for probe in ("readinessProbe", "livenessProbe"):
            command = container[probe]["exec"]["command"]
            self.assertEqual(command[0], "rsp-health")
            self.assertEqual(command[command.index("--server") + 1], f"127.0.0.1:{port}")
            self.assertEqual(command[command.index("--tls-ca") + 1], ca)

    def test_servers_and_gateway_take_tls_from_the_mounted_secret(self):
        container = self.servers["spec"]["template"]["spec"]["containers"][0]
        args = container["args"]
        mounts = {m["name"]: m["mountPath"] for m in container["volumeMounts"]}
        for flag in ("--tls-cert", "--tls-key", "--tls-client-ca", "--principals"):
            self.assertTrue(args[args.index(flag) + 1].startswith(mounts["tls"] + "/"), flag)
        for workload in (self.servers, self.gateway):
            volumes = {v["name"]: v for v in workload["spec"]["template"]["spec"]["volumes"]}
            self.assertEqual(volumes["tls"]["secret"]["secretName"], "rsp-tls")

    def test_gateway_config_routes_to_every_replica_and_is_current(self):
        replicas = self.servers["spec"]["replicas"]
        service = self.servers["spec"]["serviceName"]
        port = self.service(service)["spec"]["ports"][0]["port"]
        gateway_port = self.gateway["spec"]["template"]["spec"]["containers"][0]["ports"][0]
        backends = [f"{self.servers['metadata']['name']}-{i}.{service}:{port}"
                    for i in range(replicas)]
        gateway_mounts = {m["name"]: m["mountPath"] for m in
                          self.gateway["spec"]["template"]["spec"]["containers"][0]["volumeMounts"]}
        expected = render_gateway(f"0.0.0.0:{gateway_port['containerPort']}", backends,
                                  tls=gateway_mounts["tls"])
        config = self.by_kind["ConfigMap"][0]
        self.assertEqual(config["data"]["nginx.conf"], expected,
                         "regenerate the ConfigMap with docker/gateway/render-config.sh")

    def test_gateway_mounts_its_config_where_the_entrypoint_reads_it(self):
        pod = self.gateway["spec"]["template"]["spec"]
        mount = pod["containers"][0]["volumeMounts"][0]
        volume = next(v for v in pod["volumes"] if v["name"] == mount["name"])
        self.assertEqual(volume["configMap"]["name"],
                         self.by_kind["ConfigMap"][0]["metadata"]["name"])
        entrypoint = (DOCKER / "gateway" / "gateway-entrypoint.sh").read_text()
        self.assertIn(f"config={mount['mountPath']}/nginx.conf", entrypoint)

    def test_each_replica_keeps_its_sessions_on_its_own_volume_claim(self):
        container = self.servers["spec"]["template"]["spec"]["containers"][0]
        args = container["args"]
        data_dir = args[args.index("--data-dir") + 1]
        claims = {c["metadata"]["name"] for c in self.servers["spec"]["volumeClaimTemplates"]}
        mounts = {m["mountPath"]: m["name"] for m in container["volumeMounts"]}
        self.assertIn(mounts.get(data_dir), claims)

    def test_pods_run_as_the_users_the_images_make(self):
        stages = dockerfile_stages()
        for workload, stage in ((self.servers, "runtime"), (self.gateway, "gateway")):
            uid = workload["spec"]["template"]["spec"]["securityContext"]["runAsUser"]
            self.assertTrue(any(f"--uid {uid}" in line for line in stages[stage]), stage)


class ComposeFileTest(unittest.TestCase):
    def setUp(self):
        self.compose = yaml.safe_load((DOCKER / "compose.yaml").read_text())
        self.services = self.compose["services"]

    def test_services_build_stages_of_the_dockerfile(self):
        stages = dockerfile_stages()
        for name, service in self.services.items():
            self.assertIn(service["build"]["target"], stages, name)
            self.assertEqual((DOCKER / service["build"]["context"] /
                              service["build"]["dockerfile"]).resolve(), DOCKER / "Dockerfile")

    def test_every_address_names_a_service(self):
        for name, service in self.services.items():
            for arg in service.get("command", []):
                match = re.fullmatch(r"([a-z-]+):(\d+)", str(arg))
                if match:
                    self.assertIn(match.group(1), self.services, f"{name}: {arg}")

    def test_waiting_on_a_healthy_server_uses_the_images_healthcheck(self):
        runtime = dockerfile_stages()["runtime"]
        self.assertTrue(any(line.startswith("HEALTHCHECK") for line in runtime))
        waits = [s["depends_on"]["server"]["condition"] for s in self.services.values()
                 if "server" in s.get("depends_on", {})]
        self.assertTrue(waits)
        self.assertTrue(all(condition == "service_healthy" for condition in waits))

    def test_the_server_keeps_its_sessions_on_a_named_volume(self):
        server = self.services["server"]
        data_dir = server["command"][server["command"].index("--data-dir") + 1]
        named = {v.split(":")[0] for v in server["volumes"] if v.split(":")[1] == data_dir}
        self.assertTrue(named & set(self.compose["volumes"]), server["volumes"])

    def test_every_client_of_the_server_uses_tls_and_a_token(self):
        server = self.services["server"]["command"]
        self.assertIn("--tls-cert", server)
        self.assertIn("--principals", server)
        for name, service in self.services.items():
            command = [str(arg) for arg in service.get("command", [])]
            if "server:50051" in command:
                self.assertIn("--tls-ca", command, name)
                self.assertIn("--token-file", command, name)

    def test_the_demo_has_a_server_robot_bridge_and_watcher(self):
        entrypoints = {s.get("entrypoint", ["rsp-server"])[0] for s in self.services.values()}
        self.assertLessEqual({"rsp-server", "rsp-player-sim", "rsp-player-bridge", "rsp-watch"},
                             entrypoints)


class DockerfileTest(unittest.TestCase):
    def test_the_image_builds_every_binary_of_the_project(self):
        binaries = set()
        for folder in ("server", "clients", "bench"):
            for cmake in (ROOT / folder).rglob("CMakeLists.txt"):
                binaries |= set(re.findall(r"add_executable\((rsp-[a-z-]+)",
                                           cmake.read_text()))
        build = "\n".join(dockerfile_stages()["build"])
        for binary in binaries:
            self.assertIn(binary, build.split("--target", 1)[1].split("&&", 1)[0], binary)
            self.assertRegex(build, rf"/build/\S*/{binary}\b", binary)


if __name__ == "__main__":
    unittest.main(verbosity=2)
