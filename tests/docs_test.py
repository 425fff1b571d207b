"""The README and docs/ as a newcomer meets them: every link resolves (files and headings),
every command in a fenced block names a program, script or tool that exists, no line is over
100 characters, and the README stays an entrance (at most 250 lines).

Run by ctest with the build folder as argument: build/... programs are looked up there.
"""
import pathlib
import re
import shlex
import shutil
import sys
import unittest

ROOT = pathlib.Path(__file__).resolve().parent.parent
BUILD = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "build"
PAGES = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
# Tools a page may name that are not built here: the container engines and the cluster are
# documented for machines that have them (setup.sh --containers installs podman).
EXTERNAL = {"podman", "docker", "kubectl", "evo_ape"}
# Words that run the program after them, and the shell's own commands.
PREFIXES = {"do", "then", "else", "sudo", "env", "exec"}
BUILTINS = {"cd", "export", "echo", "printf", "done", "fi"}


def slug(heading):
    """GitHub's anchor of a heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def anchors(page):
    return {slug(line.lstrip("#")) for line in page.read_text().splitlines()
            if line.startswith("#")}


def fenced_commands(page):
    """Each command of each fenced block, continuation lines joined, with its line number."""
    lines = page.read_text().splitlines()
    inside, pending, start = False, "", 0
    for number, line in enumerate(lines, 1):
        if line.startswith("```"):
            inside = not inside
            continue
        if not inside:
            continue
        if not pending:
            start = number
        pending += line.rstrip("\\") + " "
        if line.endswith("\\"):
            continue
        command, pending = pending.split("#", 1)[0].strip(), ""
        if command:
            yield start, command


def programs(command):
    """The programs a shell line runs: the first word of each part between ;, &&, | and &."""
    lexer = shlex.shlex(command.replace("$(", " ").replace(")", " "), posix=True,
                        punctuation_chars=";&|")
    lexer.whitespace_split = True
    parts, words = [], []
    for token in lexer:
        if set(token) <= set(";&|"):
            parts.append(words)
            words = []
        else:
            words.append(token)
    parts.append(words)
    for words in parts:
        while words and (re.match(r"^\w+=", words[0]) or words[0] in PREFIXES):
            words = words[1:]
        if words and words[0] not in BUILTINS and words[0] != "for":  # A loop's body is a part.
            yield words[0]


def exists(program):
    if program.startswith("build/") or program.startswith("build-native/"):
        return (BUILD / program.split("/", 1)[1]).is_file()
    if "/" in program:
        return (ROOT / program).is_file()
    return program in EXTERNAL or shutil.which(program) is not None


class DocsTest(unittest.TestCase):
    def test_the_readme_is_an_entrance(self):
        lines = (ROOT / "README.md").read_text().splitlines()
        self.assertLessEqual(len(lines), 250)
        commands = [c for _, c in fenced_commands(ROOT / "README.md")]
        self.assertEqual(commands[:2], ["./scripts/demo.sh", "./scripts/test.sh"])

    def test_every_page_opens_with_what_it_is_for(self):
        for page in PAGES[1:]:
            text = page.read_text().split("\n\n")
            self.assertTrue(text[0].startswith("# "), page.name)
            self.assertGreater(len(text[1]), 40, f"{page.name}: no opening paragraph")

    def test_no_line_is_over_100_characters(self):
        for page in PAGES:
            for number, line in enumerate(page.read_text().splitlines(), 1):
                self.assertLessEqual(len(line), 100, f"{page.name}:{number}")

    def test_every_link_resolves(self):
        checked = 0
        for page in PAGES:
            for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
                if re.match(r"^[a-z]+:", target):
                    continue
                path, _, anchor = target.partition("#")
                resolved = (page.parent / path).resolve() if path else page
                self.assertTrue(resolved.exists(), f"{page.name}: {target}")
                if anchor:
                    self.assertIn(anchor, anchors(resolved), f"{page.name}: {target}")
                checked += 1
        self.assertGreater(checked, 20)

    def test_every_command_names_something_that_exists(self):
        checked = 0
        for page in PAGES:
            for number, command in fenced_commands(page):
                for program in programs(command):
                    self.assertTrue(exists(program), f"{page.name}:{number}: {program}")
                    checked += 1
        self.assertGreater(checked, 20)


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)
