"""MkDocs hook: the command-line reference, rendered from cgda's own argparse parser at build time.

A page that holds the line ``<!-- cli-reference -->`` gets it replaced by one section per subcommand of
:func:`cgda.cli.build_parser`: its help line, description, usage and a table of its arguments. Nothing is
copied by hand, so an option added to the parser appears in the documentation at the next build.
"""

from __future__ import annotations

import argparse
import os

MARKER = "<!-- cli-reference -->"
USAGE_COLUMNS = "100"  # argparse wraps the usage lines to the terminal's width: fix it for reproducible pages


def on_page_markdown(markdown: str, page, config, files) -> str:
    if MARKER not in markdown:
        return markdown
    return markdown.replace(MARKER, cli_reference())


def cli_reference() -> str:
    """Markdown for ``cgda`` and each of its subcommands, in the parser's order."""
    os.environ["COLUMNS"] = USAGE_COLUMNS
    from cgda.cli import build_parser

    parser = build_parser()
    subcommands = _subcommands(parser)
    sections = [_overview(parser, subcommands)]
    sections += [_subcommand(name, help_line, sub) for name, (help_line, sub) in subcommands.items()]
    return "\n\n".join(sections) + "\n"


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, tuple[str, argparse.ArgumentParser]]:
    """Each subcommand's name -> (its one-line help, its parser)."""
    (action,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {choice.dest: choice.help or "" for choice in action._choices_actions}
    return {name: (helps.get(name, ""), sub) for name, sub in action.choices.items()}


def _overview(parser: argparse.ArgumentParser, subcommands: dict) -> str:
    rows = [f"| [`cgda {name}`](#cgda-{name}) | {_cell(help_line)} |" for name, (help_line, _) in subcommands.items()]
    return "\n".join(
        [
            parser.description or "",
            "",
            f"```text\n{parser.format_usage().strip()}\n```",
            "",
            "| command | what it does |",
            "|---|---|",
            *rows,
        ]
    )


def _subcommand(name: str, help_line: str, parser: argparse.ArgumentParser) -> str:
    lines = [f"## cgda {name}", "", _sentence(help_line), ""]
    if parser.description:
        lines += [parser.description, ""]
    lines += [f"```text\n{parser.format_usage().strip()}\n```", ""]
    formatter = parser._get_formatter()
    for group in parser._action_groups:
        actions = [a for a in group._group_actions if a.help is not argparse.SUPPRESS]
        if actions:
            lines += [f"**{group.title}**", "", "| argument | default | what |", "|---|---|---|"]
            lines += [_argument_row(action, formatter) for action in actions]
            lines.append("")
    return "\n".join(lines)


def _argument_row(action: argparse.Action, formatter: argparse.HelpFormatter) -> str:
    name = ", ".join(action.option_strings) or action.dest
    if action.option_strings and action.nargs != 0 and action.choices is None:
        name += f" {formatter._metavar_formatter(action, action.dest.upper())(1)[0]}"
    what = formatter._expand_help(action) if action.help else ""
    if action.choices is not None:
        what = f"one of {', '.join(f'`{choice}`' for choice in action.choices)}" + (f"; {what}" if what else "")
    if action.required and action.option_strings:
        what = "required" + (f"; {what}" if what else "")
    return f"| `{name}` | {_default(action)} | {_cell(what)} |"


def _default(action: argparse.Action) -> str:
    if action.nargs == 0 or action.default in (None, argparse.SUPPRESS, []):
        return ""
    return f"`{action.default}`"


def _sentence(text: str) -> str:
    return text[:1].upper() + text[1:] + ("" if text.endswith(".") else ".") if text else ""


def _cell(text: str) -> str:
    """Text that stays inside one Markdown table cell."""
    return " ".join(text.split()).replace("|", "\\|")
