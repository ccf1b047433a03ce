<?xml version="1.0" encoding="UTF-8"?>
<!-- FMI4j (Maven Central) for tests/test_third_party_host.py: `mvn dependency:copy-dependencies`
     fetches the pinned importer and its dependencies; the host is compiled with javac. -->
<project xmlns="http://maven.apache.org/POM/4.0.0">
  <modelVersion>4.0.0</modelVersion>
  <groupId>org.antenna-servo</groupId>
  <artifactId>fmi4j-host</artifactId>
  <version>1</version>
  <dependencies>
    <dependency>
      <groupId>info.laht.fmi4j</groupId>
      <artifactId>fmi-import</artifactId>
      <version>0.38.0</version>
    </dependency>
  </dependencies>
  <build>
    <plugins>
      <plugin>
        <groupId>org.apache.maven.plugins</groupId>
        <artifactId>maven-dependency-plugin</artifactId>
        <version>3.6.1</version>
      </plugin>
    </plugins>
  </build>
</project>
